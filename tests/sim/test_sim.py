import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin import sim
from twin.model import trajectory
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.paper import PaperModel
from twin.model.params import RobotParams


def _reference_run(scenario: str, duration: float) -> np.ndarray:
    """The same sampled-data loop written out again, each period integrated by solve_ivp."""
    s = sim.build(scenario)
    traj, y = s.trajectories[0], s.state
    states = [y]
    for k in range(round(duration / s.period)):
        d = traj.sample(k * s.period)
        u = tuple(s.controller.command(y[:5], y[5:8], d.position, d.velocity, d.acceleration).tolist())
        sol = solve_ivp(lambda t, y, u=u: s.plant.rates(math, list(y), u), (0, s.period), y, method="DOP853",
                        rtol=1e-12, atol=1e-13)
        y = sol.y[:, -1]
        states.append(y)
    return np.array(states)


def test_rk4_converges_to_solve_ivp():
    reference = _reference_run("table3", 6.0)
    errors = []
    for substeps in (1, 2, 4):
        s = sim.build("table3", substeps=substeps)
        run = sim.run(s, 6.0)
        errors.append(np.abs(np.column_stack([run.q, run.xv]) - reference[:, :8]).max())
    assert errors[-1] < 1e-10
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10  # fourth order: about 16


def test_table2_posture_error_follows_eq_36():
    """e_phi(t) = -(pi/60) t e^-t, up to the zero-order hold's error, which is O(T)."""
    deviations = []
    for period in (0.02, 0.01):
        s = sim.build(sim.Scenario(**{**sim.SCENARIOS["table2"].__dict__, "period": period}))
        run = sim.run(s, 10.0)
        predicted = -(math.pi / 60) * run.t * np.exp(-run.t)
        deviations.append(np.abs(run.e[:, 2] - predicted).max())
        assert np.abs(run.e[:, 2]).max() > 0.018  # the error the paper reports is there
    peak = (math.pi / 60) / math.e  # the predicted error's largest size, at t = 1 s
    assert deviations[0] < 0.05 * peak
    assert 1.6 < deviations[0] / deviations[1] < 2.4  # halving T halves it: first order in T


def test_fleet_equals_single_robots():
    q0 = np.array([[0, 0, 0, 0, 0], [0.1, -0.05, 0.2, 0.5, -0.4], [-0.2, 0.3, -0.1, 3.0, 1.0]], dtype=float)
    fleet = sim.build("table3", n_robots=3)
    fleet.reset(q0)
    batch = sim.run(fleet, 3.0)
    for i in range(3):
        single = sim.build("table3")
        single.reset(q0[i])
        one = sim.run(single, 3.0)
        assert np.allclose(batch.q[:, i], one.q, rtol=0, atol=1e-13)
        assert np.allclose(batch.u[:, i], one.u, rtol=0, atol=1e-13)


def test_fleet_with_its_own_trajectories_and_gains():
    fleet = sim.build("table3", n_robots=2)
    fleet.set_trajectory(trajectory.make("spin"), robots=[1])
    fleet.set_gains(Gains([[1.69] * 3, [4.0] * 3], [[2.6] * 3, [4.0] * 3]))
    run = sim.run(fleet, 2.0)
    lone = sim.Simulation(PaperModel(), ResolvedAccelerationController(PaperModel(), Gains(4.0, 4.0)),
                          trajectory.make("spin"), np.zeros(5))
    assert np.allclose(run.q[:, 1], sim.run(lone, 2.0).q, atol=1e-13)


@pytest.mark.parametrize("n_robots", [None, 3])
@pytest.mark.parametrize("controller_params", [RobotParams(), RobotParams(L1=0.5, L2=0.35)])
def test_torques_are_the_controllers_whether_or_not_it_shares_the_plants_frames(n_robots, controller_params):
    """The simulator hands the plant's caster frames to the controller only when the
    controller's model has the plant's L1, L2; either way u is what the controller computes
    on its own from the sampled state (Eq 35)."""
    s = sim.build("table3", controller_params=controller_params, n_robots=n_robots)
    s.step(7)
    now = s.observe()
    alone = s.controller.command(now.q, now.xv, now.xd, now.xvd, now.xad)
    assert np.array_equal(now.u, alone)  # with L1, L2 apart, the plant's frames give other torques


def test_a_replaced_plant_moves_by_its_own_frames():
    """Caster frames cached at an instant belong to the plant that made them: after the plant
    is replaced (set_plant), advance integrates the new plant."""
    s = sim.build("table3")
    s.step(5)
    u = tuple(s.observe().u.tolist())  # the old plant's frames are now cached for this instant
    y = s.state
    s.set_plant(PaperModel(RobotParams(L1=0.5, L2=0.35)))
    s.advance(u)
    fresh = sim.Simulation(s.plant, s.controller, s.trajectories[0], y[:5], y[5:8])
    fresh.advance(u)
    assert np.array_equal(s.state[:8], fresh.state[:8])


def test_time_is_an_integer_count_of_periods():
    s = sim.build("table3")
    s.step(12345)
    assert s.k == 12345 and s.t == 12345 * 0.02


def test_csv_has_the_documented_columns(tmp_path):
    run = sim.run(sim.build("table2"), 1.0)
    path = tmp_path / "run.csv"
    run.write_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == "t,x,y,phi,phi1,phi2,xdot,ydot,phidot,ur1,ul1,ur2,ul2,ex,ey,ephi,xd,yd,phid"
    assert len(lines) == 1 + 51
    back = sim.Run.read_csv(path)
    assert np.array_equal(back.q, run.q) and np.array_equal(back.u, run.u) and np.array_equal(back.e, run.e)


def test_unknown_scenario_and_bad_settings():
    with pytest.raises(sim.ScenarioError, match=r"unknown scenario 'table4'.*table2, table3"):
        sim.scenario("table4")
    with pytest.raises(ValueError, match="substeps"):
        sim.build("table2", substeps=0)
    with pytest.raises(ValueError, match="duration"):
        sim.run(sim.build("table2"), float("nan"))
    with pytest.raises(ValueError, match="finite"):
        sim.build("table2").reset(np.array([0, 0, np.nan, 0, 0]))
