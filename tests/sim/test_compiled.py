"""twin.sim.compiled: the compiled backend steps exactly what the Python backend steps."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from twin import sim
from twin.model import trajectory
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.exact import ExactModel
from twin.model.models import make_model
from twin.model.paper import PaperModel
from twin.model.params import RobotParams
from twin.sim import compiled, simulation

MODELS = ("paper", "exact")


def twins(spec="table3", **kwargs) -> tuple[sim.Simulation, sim.Simulation]:
    """The same scenario on both backends."""
    return (sim.build(spec, backend="compiled", **kwargs), sim.build(spec, backend="python", **kwargs))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("plant", MODELS)
@pytest.mark.parametrize("controller", MODELS)
def test_one_robot_runs_are_identical_to_the_last_bit(plant, controller):
    fast, slow = twins(plant=plant, controller=controller, substeps=2)
    assert (fast.backend, slow.backend) == ("compiled", "python")
    a, b = sim.run(fast, 60.0), sim.run(slow, 60.0)
    for name in ("q", "xv", "theta", "w", "u", "e"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.abs(a.e).max() > 1e-3  # a run that tracks something, not a robot at rest


@pytest.mark.timeout(60)
def test_a_mixed_fleet_agrees_with_numpy():
    """Per-robot parameters, gains and trajectories, on the machine's plant and the paper's controller."""
    n = 7
    plant_params = [RobotParams(m=180.0 + 10 * i, L1=0.3 + 0.01 * i) for i in range(n)]
    ctrl_params = [RobotParams(m=180.0 - 5 * i) for i in range(n)]
    trajectories = [trajectory.make("circle"), trajectory.make("figure8")] * 3 + [trajectory.Table3()]
    gains = Gains(kp=np.linspace(1.0, 3.0, 3 * n).reshape(n, 3), kv=np.full((n, 3), 2.5))
    q0 = np.zeros((n, 5))
    runs = []
    for backend in ("compiled", "python"):
        controller = ResolvedAccelerationController(make_model("paper", ctrl_params), gains)
        s = sim.Simulation(make_model("exact", plant_params), controller, trajectories, q0, backend=backend)
        assert s.backend == backend
        runs.append(sim.run(s, 20.0))
    a, b = runs
    assert np.abs(a.q - b.q).max() < 1e-12
    assert np.abs(a.u - b.u).max() < 1e-10
    assert np.abs(a.q[-1, :, 0] - a.q[-1, 0, 0]).max() > 0.01  # the robots did differ


def test_torques_from_outside_and_resets_match():
    """advance() with given torques (the bridge's path) and reset() between steps."""
    rng = np.random.default_rng(3)
    fast, slow = twins(n_robots=3)
    for k in range(60):
        if k % 20 == 10:
            q0 = rng.normal(size=(3, 5))
            fast.reset(q0)
            slow.reset(q0)
        if k % 3:
            fast.step()
            slow.step()
        else:
            u = rng.normal(size=(4, 3)) * 0.5
            fast.advance(tuple(u))
            slow.advance(tuple(u))
    assert np.abs(fast.state - slow.state).max() < 1e-12
    assert fast.k == slow.k == 60


def test_new_parameters_and_models_take_effect():
    fast, slow = twins()
    for s in (fast, slow):
        s.step(50)
        s.set_plant(ExactModel(RobotParams(m=230.0)))
        s.set_controller_model(PaperModel(RobotParams(L1=0.32)))
        s.step(50)
    assert fast.backend == "compiled"
    assert np.array_equal(fast.state, slow.state)
    untouched = sim.build("table3")
    untouched.step(100)
    assert np.abs(untouched.state - fast.state).max() > 1e-6


class _Custom(PaperModel):
    """A model of the user's own: it may override anything, so it is never compiled."""


def test_models_the_kernels_do_not_know_run_on_python():
    auto = sim.Simulation(_Custom(), ResolvedAccelerationController(), trajectory.Table3(), np.zeros(5))
    assert auto.backend == "python"
    auto.step(5)
    assert np.all(np.isfinite(auto.state))
    with pytest.raises(ValueError, match=r"compiled.*knows the models"):
        sim.Simulation(_Custom(), ResolvedAccelerationController(), trajectory.Table3(), np.zeros(5),
                       backend="compiled")
    with pytest.raises(ValueError, match="unknown backend 'fast'"):
        sim.build("table3", backend="fast")


def test_a_simulation_switches_backend_with_its_models():
    s = sim.build("table3")
    s.step(10)
    s.set_plant(_Custom())
    assert s.backend == "python"
    s.step(10)
    s.set_plant(PaperModel())
    assert s.backend == "compiled"
    s.step(10)
    reference = sim.build("table3", backend="python")
    reference.step(10)
    reference.set_plant(_Custom())
    reference.step(20)
    assert np.array_equal(s.state, reference.state)


def test_constants_hold_both_models_per_robot():
    params = [RobotParams(), RobotParams(m1=12.0, s1=0.06)]
    shared, per_robot = compiled.constants(PaperModel()), compiled.constants(PaperModel(params))
    assert shared.shape == (1,) and per_robot.shape == (2,)
    assert per_robot["geometry"]["s1"].tolist() == [RobotParams().s1, 0.06]
    exact = ExactModel(params)
    assert per_robot["exact1"]["m"].tolist() == exact.c1.m.tolist()
    assert per_robot["paper1"]["muX"][1] == pytest.approx(12.0 + 2 * RobotParams().Iw1 / RobotParams().r1 ** 2)


def test_the_cache_is_named_after_the_sources(monkeypatch, tmp_path):
    monkeypatch.setenv("OMNITWIN_CACHE_DIR", str(tmp_path))
    first = compiled.cache_dir()
    assert first.parent == tmp_path and first.name.startswith("numba-")
    assert compiled.cache_dir() == first  # the same sources, the same place
    monkeypatch.setattr(np, "__version__", "0.0.0")  # the name also covers the stack it was built with
    assert compiled.cache_dir() != first
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    monkeypatch.setenv("OMNITWIN_CACHE_DIR", str(blocked / "cache"))  # cannot be made: fall back to the temp dir
    fallback = compiled.cache_dir()
    assert fallback.name.startswith("numba-") and fallback.parent.parent == Path(tempfile.gettempdir())


def test_a_cache_that_cannot_be_written_seeds_one_that_can(monkeypatch, tmp_path):
    """A read-only root or another user's cache: its kernels are copied to the first writable
    candidate (the temporary directory); none writable: None (compiled in memory).

    Writability is what :func:`compiled._writable` finds; as root every directory is writable,
    so the test says which are not (docker/smoke.sh runs the real read-only root)."""
    seed_base, temp = tmp_path / "image-cache", tmp_path / "tmp"
    monkeypatch.setenv("OMNITWIN_CACHE_DIR", str(seed_base))
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    name = compiled.cache_dir().name
    (seed_base / name / "sub").mkdir(parents=True, exist_ok=True)
    (seed_base / name / "sub" / "kernel.nbi").write_bytes(b"index")
    (seed_base / name / "sub" / "kernel.nbc").write_bytes(b"code")
    writable = compiled._writable
    monkeypatch.setattr(compiled, "_writable", lambda path: not path.is_relative_to(seed_base) and writable(path))
    copy = compiled.cache_dir()
    assert copy == temp / f"omnitwin-{os.getuid()}" / name
    assert (copy / "sub" / "kernel.nbi").read_bytes() == b"index"
    assert (copy / "sub" / "kernel.nbc").read_bytes() == b"code"
    monkeypatch.setattr(compiled, "_writable", lambda path: False)
    assert compiled.cache_dir() is None


def test_kernels_agree_with_the_models_on_random_states():
    """One kernel call against Model.rates by RK4 and the controller's compute, state by state
    (with no drive limit: ``limit`` infinite)."""
    rng = np.random.default_rng(11)
    for model in (PaperModel(), ExactModel()):
        code, Ks = compiled.kind(model), compiled.constants(model)
        for _ in range(20):
            y = rng.normal(size=12).tolist()
            u = (rng.normal(size=4) * 0.5).tolist()
            expected = simulation._rk4(lambda s, model=model, u=u: model.rates(math, s, u), y, 0.01, 3, True)
            Y = np.array(y).reshape(12, 1)
            compiled.integrate(code, Ks, Y, np.array(u).reshape(4, 1), 0.01, 3, np.empty((10, 1)), False, math.inf)
            assert Y[:, 0].tolist() == expected
            d = rng.normal(size=9)
            controller = ResolvedAccelerationController(model)
            u_ref, e_ref = controller.compute(math, y, *d.reshape(3, 3).tolist(), [1.0] * 3, [2.0] * 3)
            U, E, F = np.empty((4, 1)), np.empty((3, 1)), np.empty((10, 1))
            compiled.control(code, Ks, np.array(y).reshape(12, 1), d.reshape(9, 1), np.ones((3, 1)),
                             np.full((3, 1), 2.0), U, E, F, math.inf)
            assert U[:, 0].tolist() == list(u_ref) and E[:, 0].tolist() == list(e_ref)


def test_the_kernels_clamp_torques_to_the_drive_limit():
    """Both kernels deliver at most the drives' limit, whatever the controller or caller asks."""
    model = PaperModel()
    code, Ks = compiled.kind(model), compiled.constants(model)
    y = np.zeros((12, 1))
    U, E, F = np.empty((4, 1)), np.empty((3, 1)), np.empty((10, 1))
    far = np.array([[5.0], [5.0], [0.0], [0.0], [0.0], [0.0], [0.0], [0.0], [0.0]])  # 5 m off: a huge torque
    compiled.control(code, Ks, y, far, np.full((3, 1), 100.0), np.full((3, 1), 20.0), U, E, F, 0.5)
    assert np.abs(U).max() == 0.5
    clamped, free = y.copy(), y.copy()
    compiled.integrate(code, Ks, clamped, np.full((4, 1), 1e3), 0.02, 1, F, False, 0.5)
    compiled.integrate(code, Ks, free, np.full((4, 1), 0.5), 0.02, 1, F, False, math.inf)
    assert clamped.tolist() == free.tolist()


def test_one_compiled_variant_serves_every_simulation():
    """warm_up() compiles for the argument types twin.sim passes, so no run compiles mid-step."""
    compiled.warm_up()
    for kwargs in ({}, {"n_robots": 4}, {"n_robots": 4, "plant": "exact", "controller": "exact"}):
        s = sim.build("table3", **kwargs)
        s.set_gains(Gains(kp=np.full((4, 3), 2.0), kv=np.full((4, 3), 3.0)) if kwargs else Gains())
        s.step(3)
        s.advance((0.1, 0.2, 0.3, 0.4))
    sim.build("table3", n_robots=simulation.PARALLEL_FROM).step(3)  # the parallel kernel
    for kernel in (compiled.control, compiled.integrate, compiled.periods, compiled.periods_parallel):
        assert len(kernel.signatures) == 1, kernel


@pytest.mark.timeout(120)
def test_serial_and_parallel_fleets_give_each_robot_the_same_bits():
    """A mixed fleet of PARALLEL_FROM robots (per-robot plants, controllers, gains, trajectories):
    the parallel kernel, the serial one and one period per call (the server's path) agree to
    the last bit, robot by robot, in every recorded value and in the state."""
    n = simulation.PARALLEL_FROM
    kinds = [trajectory.make("circle"), trajectory.make("figure8"), trajectory.Table3()]

    def fleet() -> sim.Simulation:
        plant = make_model("exact", [RobotParams(m=22.0 + 0.5 * i, L1=0.39 + 0.001 * i) for i in range(n)])
        controller = ResolvedAccelerationController(
            make_model("paper", [RobotParams(m=22.0 - 0.1 * i) for i in range(n)]),
            Gains(kp=np.linspace(1.0, 3.0, 3 * n).reshape(n, 3), kv=np.full((n, 3), 2.5)))
        q0 = np.random.default_rng(5).normal(scale=0.1, size=(n, 5))
        return sim.Simulation(plant, controller, [kinds[i % 3] for i in range(n)], q0, backend="compiled")

    parallel, serial, stepped = fleet(), fleet(), fleet()
    serial.parallel = False
    assert parallel.parallel and compiled.periods_parallel.targetoptions.get("parallel")
    a, b = sim.run(parallel, 12.0), sim.run(serial, 12.0)
    for name in ("q", "xv", "theta", "w", "u", "e"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for _ in range(round(12.0 / stepped.period)):
        stepped.step()
    assert np.array_equal(parallel.state, serial.state)
    assert np.array_equal(parallel.state, stepped.state)
    assert np.abs(a.q[-1, :, 0] - a.q[-1, 0, 0]).max() > 0.01  # the robots did differ
    parallel.step(50)
    serial.step(50)
    assert np.array_equal(parallel.state, serial.state)
