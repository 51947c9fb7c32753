"""The emulated interface board (twin.hardware): conversions, counters, dead reckoning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin import sim
from twin.hardware import board as hw
from twin.hardware import prototype
from twin.model.params import ParameterError, RobotParams

T = 0.02


# -- the paper's constants --------------------------------------------------------------------


def test_constants_reproduce_the_papers_GO_GI_GIs():
    board = hw.BoardParams()
    assert np.round(board.GO(RobotParams(), T), 2).tolist() == [4.06, 4.12, 3.89, 4.25]  # Eq 41
    assert round(board.GI(T), 3) == 0.223  # Eq 45
    assert round(board.GIs(T), 3) == 0.126  # Eq 46
    # The encoder resolutions are the integers nearest to what the paper's GI and GIs imply.
    assert board.Qw == round(2 * math.pi / (0.223 * T))
    assert board.Qs == round(2 * math.pi / (0.126 * T))
    assert board.lsb == pytest.approx(16 / 4096)


# -- torque -> voltage -> torque --------------------------------------------------------------


def _round_trip(board: hw.BoardParams, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    robot = RobotParams()
    restorative = prototype.DrivingRestorative(board.GO(robot, T), board.dac_range, u.shape[1:-1])
    drive = hw.Board(board, robot, T, u.shape[1:-1])
    volts = np.array([restorative.update(uk) for uk in u])
    back = np.array([drive.output(v) for v in volts])
    return volts, back


def test_torque_voltage_torque_within_the_dac_resolution(rng):
    board = hw.BoardParams()
    u = rng.normal(0, 0.01, (2000, 3, 4))  # a fleet of 3; the voltages stay within the linear +-4 V
    u -= u.mean(axis=0)
    volts, back = _round_trip(board, u)
    assert np.abs(volts).max() < 4.0
    GO = board.GO(RobotParams(), T)
    lsb_torque = board.lsb / GO
    err = back - u
    assert np.abs(err).max() <= lsb_torque.max() * (1 + 1e-9)  # each period within one LSB / GO
    assert np.abs(err).max() > 0.1 * lsb_torque.min()  # the D/A's quantization is really there
    # The sums telescope: the torque delivered so far is within half an LSB / GO of the command.
    assert np.abs(np.cumsum(err, axis=0)).max() <= 0.5 * lsb_torque.max() * (1 + 1e-9)
    # Eq 40 step by step is the running sum of driving_voltage.
    assert np.allclose(volts, prototype.driving_voltage(u, GO), atol=1e-12)


def test_ideal_board_returns_the_torque(rng):
    u = rng.normal(0, 0.05, (500, 4))
    u -= u.mean(axis=0)
    _, back = _round_trip(hw.BoardParams.ideal(), u)
    assert np.abs(back - u).max() < 1e-7


def test_dac_saturates_and_flags():
    board = hw.BoardParams()
    out, sat = hw.dac(np.array([0.0, 3.0, 9.0, -12.0]), board)
    assert out[0] == 0.0 and abs(out[1] - 3.0) <= board.lsb / 2
    assert out[2] == pytest.approx(8.0 - board.lsb) and out[3] == -8.0
    assert sat.tolist() == [False, False, True, True]
    out, sat = hw.dac(np.array([np.nan, np.inf, 1.0, 0.0]), board)
    assert out[:2].tolist() == [0.0, 0.0] and sat.tolist() == [True, True, False, False]
    # exactly on a rail (where the prototype's anti-windup holds its sum) is at the rail too
    out, sat = hw.dac(np.array([-8.0, 8.0 - board.lsb, -8.0 + board.lsb, 8.0 - 2 * board.lsb]), board)
    assert out[0] == -8.0 and sat.tolist() == [True, True, False, False]


def test_a_voltage_held_at_the_rail_delivers_no_torque():
    board = hw.BoardParams(drive_curve=((8.0, 8.0),))
    robot = RobotParams()
    restorative = prototype.DrivingRestorative(board.GO(robot, T), board.dac_range)
    drive = hw.Board(board, robot, T)
    delivered = np.array([drive.output(restorative.update(np.full(4, 0.2))) for _ in range(40)])
    assert np.all(delivered[0] == pytest.approx(0.2, abs=1e-3))
    assert np.all(delivered[-5:] == 0.0)  # the sum is at the rail: nothing more gets through
    assert drive.saturated.all()
    # Anti-windup: the first reversed torque gets through at once.
    assert np.all(drive.output(restorative.update(np.full(4, -0.1))) == pytest.approx(-0.1, abs=1e-3))
    assert not drive.saturated.any()
    # and the lower rail, where the sum is held at exactly -8 V, the same
    delivered = np.array([drive.output(restorative.update(np.full(4, -0.2))) for _ in range(80)])
    assert np.all(delivered[-5:] == 0.0) and drive.saturated.all()


def test_drive_curve_flattens_beyond_4_volts():
    board = hw.BoardParams()  # default curve: linear to 4 V, half the slope beyond
    robot = RobotParams()
    for start, ratio in ((1.0, 1.0), (5.0, 0.5)):
        drive = hw.Drive(board, robot, T)
        drive.reset()
        drive.torque(np.full(4, start))  # after a reset the first command is the reference
        u = drive.torque(np.full(4, start + 0.5))
        assert np.allclose(u, ratio * robot.Iw1 * 0.5 / (board.G_prime * T))


def test_torque_limit_spreads_a_step_over_periods_and_loses_nothing():
    board = hw.BoardParams(drive_curve=((8.0, 8.0),), torque_limit=0.1)
    robot = RobotParams()
    drive = hw.Drive(board, robot, T)
    drive.torque(np.zeros(4))
    step = 0.35 * board.GO(robot, T)  # a torque of 0.35 N m in one period
    u = np.array([drive.torque(step) for _ in range(6)])
    assert np.abs(u).max() == pytest.approx(0.1)
    assert np.allclose(u.sum(axis=0), 0.35)
    assert np.all(u[-2:] == 0.0)


def test_stopped_drive_brakes_and_rearms_without_a_jump():
    board = hw.BoardParams()
    drive = hw.Drive(board, RobotParams(), T)
    w = np.array([3.0, -1.0, 0.5, -10.0])
    brake = drive.stop(w)
    assert np.all(np.sign(brake) == -np.sign(w))
    assert np.abs(brake).max() == board.brake_limit
    assert drive.torque(np.full(4, 5.0)).tolist() == [0.0] * 4  # re-armed on its first command
    assert np.all(drive.torque(np.full(4, 5.01)) > 0)


# -- encoders ----------------------------------------------------------------------------------


def test_angle_counts_angle_no_drift_over_1e5_periods(rng):
    board = hw.BoardParams()
    n = 100_000
    rate = np.cumsum(rng.normal(0, 0.05, (n, 4)), axis=0) + rng.uniform(-8, 8, 4)  # rad/s, wandering
    angle = np.concatenate([np.zeros((1, 4)), np.cumsum(rate * T, axis=0)])
    enc = hw.Encoders(board)
    pulses = np.array([enc.read(a, np.zeros(5)).wheel for a in angle])
    assert pulses.dtype == np.int64
    rebuilt = np.cumsum(pulses, axis=0) * 2 * math.pi / board.Qw
    half_count = math.pi / board.Qw
    assert np.abs(angle[-1]).max() > 100.0  # many turns
    assert np.abs(rebuilt - angle).max() <= half_count * (1 + 1e-9)
    # Rounding each period's rate to pulses instead drifts far beyond a count.
    rounded = np.cumsum(np.rint(np.diff(angle, axis=0) * board.Qw / (2 * math.pi)), axis=0) * 2 * math.pi / board.Qw
    assert np.abs(rounded - angle[1:]).max() > 10 * half_count


def test_pulses_give_eqs_42_to_44():
    board = hw.BoardParams()
    GI, GIs = board.GI(T), board.GIs(T)
    P = np.array([10, -3, 0, 7])
    assert np.allclose(prototype.wheel_rates(P, GI), GI * P)  # Eq 42
    assert np.allclose(prototype.wheel_rates(2 * P, GI, periods=2), GI * P)
    assert np.allclose(prototype.steering_rates(np.array([4, -2]), GIs), [4 * GIs, -2 * GIs])  # Eq 43
    assert np.allclose(prototype.steering_increment(np.array([4, -2]), GIs, T), [4 * GIs * T, -2 * GIs * T])  # Eq 44
    # A wheel turning at a constant rate: the period's pulses average to the rate.
    enc = hw.Encoders(board)
    w = np.array([1.3, -2.7, 0.4, 5.0])
    rates = [prototype.wheel_rates(enc.read(w * k * T, np.zeros(5)).wheel, GI) for k in range(501)]
    assert np.allclose(np.mean(rates[1:], axis=0), w, atol=GI / 500)


def test_steering_encoders_count_the_angle_relative_to_the_platform():
    board = hw.BoardParams()
    enc = hw.Encoders(board)
    q = np.array([0.0, 0.0, 1.0, 1.0, 1.0])
    first = enc.read(np.zeros(4), q)
    turned = enc.read(np.zeros(4), q + np.array([0.3, -0.2, 0.5, 0.5, 0.5]))  # everything turns together
    assert turned.steer.tolist() == [0, 0] and first.steer_total.tolist() == turned.steer_total.tolist()
    swung = enc.read(np.zeros(4), q + np.array([0, 0, 0, 0.1, -0.2]))
    assert swung.steer.tolist() == [math.floor(0.1 * board.Qs / (2 * math.pi) + 0.5),
                                    math.floor(-0.2 * board.Qs / (2 * math.pi) + 0.5)]


def test_noise_is_seeded_and_latency_delays_the_counts():
    angles = np.outer(np.arange(50) * T, [2.0, -1.0, 0.5, 3.0])
    q = np.zeros(5)

    def totals(board):
        b = hw.Board(board, RobotParams(), T)
        return np.array([b.sample(a, q).wheel_total for a in angles])

    clean = totals(hw.BoardParams())
    noisy = totals(hw.BoardParams(angle_noise=0.01, seed=3))
    assert np.array_equal(noisy, totals(hw.BoardParams(angle_noise=0.01, seed=3)))
    assert not np.array_equal(noisy, totals(hw.BoardParams(angle_noise=0.01, seed=4)))
    assert 0 < np.abs(noisy - clean).max() < 20
    late = totals(hw.BoardParams(count_latency=3))
    assert np.array_equal(late[3:], clean[:-3]) and np.all(late[:3] == clean[0])


def test_dac_latency_delays_the_torque():
    robot = RobotParams()
    board = hw.BoardParams(dac_latency=2, dac_bits=24, drive_curve=((8.0, 8.0),))
    b = hw.Board(board, robot, T)
    volts = np.outer(np.arange(1, 8), np.full(4, 0.1))
    u = np.array([b.output(v) for v in volts])
    assert np.all(u[:2] == 0.0)  # the drives see nothing for two periods, then each step of 0.1 V
    assert np.allclose(u[2:], robot.Iw1 * 0.1 / (board.G_prime * T), rtol=1e-5)


# -- dead reckoning --------------------------------------------------------------------------


def _dead_reckon(run: sim.Run, board: hw.BoardParams, params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    enc = hw.Encoders(board)
    dr = prototype.DeadReckoning(params, board, run.period, run.q[0])
    enc.read(run.theta[0], run.q[0])
    est = [dr.update(*enc.read(run.theta[k], run.q[k])[:2]) for k in range(1, len(run.t))]
    return np.array([e[0] for e in est]), np.array([e[1] for e in est])


@pytest.fixture(scope="module")
def table3_run() -> sim.Run:
    return sim.run(sim.build("table3"), 60.0)


def test_dead_reckoning_tracks_a_simulated_run_within_the_quantization(table3_run):
    params = RobotParams()
    q_est, xv_est = _dead_reckon(table3_run, hw.BoardParams(), params)
    err = np.abs(q_est - table3_run.q[1:])
    assert err[:, :2].max() < 3e-4  # m, after 60 s and 3 m of path
    assert err[:, 2].max() < 5e-4  # rad
    # Eq 49: each caster angle is the platform's plus the counted relative angle, within half a
    # steering pulse of the true relative angle.
    rel_err = np.abs((q_est[:, 3:] - q_est[:, 2:3]) - (table3_run.q[1:, 3:] - table3_run.q[1:, 2:3]))
    assert rel_err.max() <= math.pi / hw.BoardParams().Qs * (1 + 1e-9)
    assert np.abs(xv_est - table3_run.xv[1:]).max() < 0.03
    # The error is the encoders' quantization: 16 times the resolution, about 16 times smaller.
    fine_err = np.abs(_dead_reckon(table3_run, hw.BoardParams(Qw=1409 * 16, Qs=2493 * 16), params)[0]
                      - table3_run.q[1:])
    assert fine_err.max(axis=0).max() < err.max(axis=0).max() / 8
    # With (nearly) exact counts what is left is the midpoint integration: micrometres.
    exact_err = np.abs(_dead_reckon(table3_run, hw.BoardParams(Qw=2**32, Qs=2**32), params)[0] - table3_run.q[1:])
    assert exact_err.max() < 1e-5


def test_dead_reckoning_of_a_fleet_equals_each_robot(table3_run):
    board = hw.BoardParams()
    params = RobotParams()
    runs = [table3_run]
    other = sim.build("circle")
    runs.append(sim.run(other, 10.0))
    fleet_enc = hw.Encoders(board)
    q0 = np.stack([r.q[0] for r in runs])
    dr = prototype.DeadReckoning(params, board, T, q0)
    fleet_enc.read(np.stack([r.theta[0] for r in runs]), q0)
    for k in range(1, 500):
        c = fleet_enc.read(np.stack([r.theta[k] for r in runs]), np.stack([r.q[k] for r in runs]))
        q, _ = dr.update(c.wheel, c.steer)
    for i, r in enumerate(runs):
        single, _ = _dead_reckon(r, board, params)
        assert np.allclose(q[i], single[498], atol=1e-12)


def test_prototype_controller_tracks_table3_through_the_board():
    """The whole prototype loop in process: counts -> dead reckoning -> RAC -> Eq 40 -> D/A -> drive."""
    duration = 20.0
    ideal = sim.run(sim.build("table3"), duration)
    errors = {}
    for label, board in (("linear", hw.BoardParams(drive_curve=((8.0, 8.0),))), ("default", hw.BoardParams())):
        s = sim.build("table3")
        b = hw.Board(board, s.plant.params, T)
        pc = prototype.PrototypeController(s.controller, board, T, s.state[:5])
        traj = s.trajectories[0]
        e = []
        for k in range(round(duration / T)):
            y = s.state
            d = traj.sample(k * T)
            e.append(d.position - y[:3])
            c = b.sample(y[8:12], y[:5])
            s.advance(tuple(b.output(pc.step(c.wheel, c.steer, d.position, d.velocity, d.acceleration)).tolist()))
        errors[label] = np.abs(np.array(e) - ideal.e[:-1]).max()
    assert errors["linear"] < 2e-3  # within 2 mm / 2 mrad of full state feedback
    assert errors["default"] < 2e-2  # the flatter drive beyond 4 V costs some tracking


# -- parameters ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("G_r1", -0.8), ("G_l2", float("nan")), ("G_r2", "0.8"), ("Qw", 1409.5), ("Qs", 0), ("Qw", True),
        ("dac_range", 0.0), ("dac_bits", 0), ("dac_bits", 40), ("torque_limit", float("inf")),
        ("brake_gain", -1.0), ("encoder_phase", 1.0), ("angle_noise", -0.1), ("count_latency", -1),
        ("dac_latency", 0.5), ("drive_curve", ((4.0, 4.0),)), ("drive_curve", ((4.0, 4.0), (3.0, 5.0), (8.0, 6.0))),
        ("drive_curve", ((4.0, 4.0), (8.0, 4.0))), ("drive_curve", "linear"), ("drive_curve", ()),
    ],
)
def test_invalid_board_params_are_rejected_with_the_field_named(field, value):
    with pytest.raises(ParameterError) as info:
        hw.BoardParams(**{field: value})
    assert info.value.field == field
    assert field in str(info.value)


def test_board_params_dict_and_toml_round_trip(tmp_path):
    board = hw.BoardParams(Qw=2048, drive_curve=((3.0, 3.0), (8.0, 5.0)), angle_noise=1e-4, count_latency=1)
    assert hw.BoardParams.from_dict(board.to_dict()) == board
    path = tmp_path / "board.toml"
    board.to_toml(path)
    assert "[board]" in path.read_text()
    assert hw.BoardParams.from_toml(path) == board
    assert board.replace(seed=5).seed == 5 and board.replace(seed=5).Qw == 2048
    with pytest.raises(ParameterError) as info:
        hw.BoardParams.from_dict({"Qx": 3})
    assert info.value.field == "Qx"
    with pytest.raises(FileNotFoundError, match="not found"):
        hw.BoardParams.from_toml(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("Qw = [")
    with pytest.raises(ValueError, match="not valid TOML"):
        hw.BoardParams.from_toml(tmp_path / "bad.toml")
    (tmp_path / "flat.toml").write_text("dac_bits = 16\n")
    assert hw.BoardParams.from_toml(tmp_path / "flat.toml").dac_bits == 16
    for name in hw.BoardParams.names():
        assert hw.BoardParams.describe(name)
