"""The regressor against the models: Y(q, xv, xv') theta is the model's generalised force."""

from __future__ import annotations

import numpy as np
import pytest

from twin.learn.regressor import drive_force, nominal_theta, period_equations, platform_frame, regressor
from twin.model.exact import ExactModel
from twin.model.machine import Machine, MachineModel
from twin.model.paper import PaperModel
from twin.model.params import RobotParams

from .emulate import ideal_run, random_payload

P = RobotParams()


def _states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = rng.uniform(-np.pi, np.pi, (n, 5))
    xv = rng.uniform(-0.5, 0.5, (n, 3))
    a = rng.uniform(-2.0, 2.0, (n, 3))
    return q, xv, a


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_regressor_times_theta_is_the_machines_torque(seed: int) -> None:
    rng = np.random.default_rng(seed)
    machine = random_payload(seed).replace(wheel_viscous=0.002, wheel_coulomb=0.003, steer_viscous=0.01,
                                           steer_coulomb=0.005)
    model = MachineModel(P, machine)
    q, xv, a = _states(rng, 50)
    u = model.inverse(q, xv, a)  # the torques the machine needs for the acceleration a
    lhs = regressor(P, q, xv, a) @ model.theta
    rhs = drive_force(P, q, u)
    assert np.max(np.abs(lhs - rhs)) < 1e-10 * max(1.0, np.max(np.abs(rhs)))
    # and forwards: the machine's acceleration under u is a again
    assert np.allclose(model.forward(q, xv, u), a, atol=1e-9)


@pytest.mark.parametrize(("casters", "model"), [("exact", ExactModel(P)), ("paper", PaperModel(P))])
def test_a_bare_machine_is_the_exact_or_the_papers_model(casters: str, model) -> None:
    q, xv, a = _states(np.random.default_rng(5), 40)
    u = model.inverse(q, xv, a)
    assert np.allclose(regressor(P, q, xv, a) @ nominal_theta(P, casters), drive_force(P, q, u), atol=1e-11)
    machine = MachineModel(P, Machine(), casters)
    assert np.allclose(machine.forward(q, xv, u), model.forward(q, xv, u), atol=1e-10)


def test_the_period_equations_hold_along_a_run() -> None:
    """Integrated over each period (momentum form), the equations of a simulated run hold to
    the quadrature's error, a ten-thousandth of the largest impulse (1.2e-5 measured)."""
    machine = random_payload(11)
    run = ideal_run("figure8", machine, 6.0)
    psi, v = platform_frame(run.q, run.xv)
    eq = period_equations(P, psi, v, run.u[:-1], run.period)
    residual = eq.Phi @ MachineModel(P, machine).theta - eq.y
    assert np.max(np.abs(residual)) < 1e-4 * np.max(np.abs(eq.y))
    nominal = eq.Phi @ nominal_theta(P) - eq.y  # Table 1's values do not fit: the payload shows
    assert np.max(np.abs(nominal)) > 100 * np.max(np.abs(residual))
