import math

import numpy as np
import pytest

from twin import sim
from twin.model import trajectory
from twin.model.control import GainError, Gains, ResolvedAccelerationController
from twin.model.paper import PaperModel


@pytest.mark.parametrize("kp,kv,match", [
    ((1, 1, float("nan")), (2, 2, 2), "finite"),
    ((1, 1, 1), (2, -2, 2), "positive"),
    ((0, 1, 1), (2, 2, 2), "positive"),
    ((1, 1), (2, 2, 2), "3 entries"),
    (("a", 1, 1), (2, 2, 2), "numbers"),
    ((1, 1, 1), (2, 2, float("inf")), "finite"),
])
def test_invalid_gains_are_rejected(kp, kv, match):
    with pytest.raises(GainError, match=match):
        Gains(kp, kv)


def test_natural_frequency_and_damping():
    g = Gains((1.69, 4.0, 1.0), (2.6, 2.0, 2.0))
    assert np.allclose(g.natural_frequency, [1.3, 2.0, 1.0])
    assert np.allclose(g.damping_ratio, [1.0, 0.5, 1.0])


def _closed_form(e0: np.ndarray, de0: np.ndarray, kp: float, kv: float, t: np.ndarray) -> np.ndarray:
    """Solution of e'' + kv e' + kp e = 0 (Eq 36), for the critically damped kv^2 = 4 kp."""
    assert math.isclose(kv * kv, 4 * kp)
    lam = kv / 2
    return (e0 + (de0 + lam * e0) * t[:, None]) * np.exp(-lam * t)[:, None]


def test_eq_36_holds_in_continuous_time():
    """Plant = controller model: as T -> 0 the error follows Eq 36, the gap shrinking as O(T)."""
    traj = trajectory.make("circle", radius=0.5, period=20.0, ramp=0.0)
    desired = traj.sample(0.0)
    q0 = np.array([0.05, -0.04, 0.03, 0.3, -0.2])
    xv0 = np.array([0.0, 0.0, 0.0])
    e0, de0 = desired.position - q0[:3], desired.velocity - xv0
    deviations = []
    for period in (4e-3, 1e-3):
        controller = ResolvedAccelerationController(PaperModel(), Gains(1.69, 2.6))
        s = sim.Simulation(PaperModel(), controller, traj, q0, xv0, period=period, substeps=2)
        run = sim.run(s, 4.0)
        deviations.append(np.abs(run.e - _closed_form(e0, de0, 1.69, 2.6, run.t)).max())
        assert deviations[-1] < 2 * period * np.abs(e0).max()
    assert 3.0 < deviations[0] / deviations[1] < 5.0


def test_command_is_the_inverse_model_at_the_rac_acceleration(rng):
    model = PaperModel()
    ctrl = ResolvedAccelerationController(model, Gains((1, 2, 3), (4, 5, 6)))
    q = rng.normal(size=(6, 5))
    xv, xd, xvd, xad = rng.normal(size=(4, 6, 3))
    a_star = xad + np.array([4, 5, 6]) * (xvd - xv) + np.array([1, 2, 3]) * (xd - q[:, :3])  # Eq 34
    u = ctrl.command(q, xv, xd, xvd, xad)
    assert np.allclose(u, model.inverse(q, xv, a_star), atol=1e-14)  # Eq 35
    assert np.allclose(ctrl.command(q[0], xv[0], xd[0], xvd[0], xad[0]), u[0], atol=1e-14)
