import numpy as np
import pytest

from tests.conftest import random_states
from twin.model import kinematics as kin
from twin.model.params import RobotParams

# docs/model.md section 8, second worked value (Table 1 parameters).
Q = np.array([2.75724189428, 0.59255287452, 2.09167616099, 2.38724177427, 0.377274653627])
XV = np.array([0.0820319650603, -0.121091471239, -0.779954516124])


def test_A_i_times_its_inverse_is_identity(params, rng):
    phi = rng.uniform(-np.pi, np.pi, 50)
    for i in (1, 2):
        prod = kin.A_i(params, phi, i) @ kin.A_i_inv(params, phi, i)
        assert np.allclose(prod, np.eye(2), atol=1e-13)


def test_B_times_B_star_is_identity(params, rng):
    phi = rng.uniform(-np.pi, np.pi, 50)
    assert np.allclose(kin.B(params, phi) @ kin.B_star(params, phi), np.eye(3), atol=1e-14)


def test_worked_values_of_model_md(params):
    assert np.allclose(kin.wheel_speeds(params, Q, XV),
                       [-13.6022757204, 4.35004038172, -12.2334412595, 0.840020667933], rtol=0, atol=1e-9)
    assert np.allclose(kin.caster_rates(params, Q, XV), [-3.45236848118, -2.51412729374], rtol=0, atol=1e-10)


def test_wheel_speeds_equal_eq_9_by_matrices(params, rng):
    q, xv = random_states(rng, 40)
    literal = (kin.A_inv(params, q[:, 3], q[:, 4]) @ kin.B_star(params, q[:, 2]) @ xv[..., None])[..., 0]
    assert np.allclose(kin.wheel_speeds(params, q, xv), literal, atol=1e-12)


def test_caster_rates_follow_eq_2_and_eq_4(params, rng):
    q, xv = random_states(rng, 40)
    w = kin.wheel_speeds(params, q, xv)
    rate1, rate2 = kin.caster_rates(params, q, xv)
    assert np.allclose(rate1, params.r1 / (2 * params.d1) * (w[:, 0] - w[:, 1]), atol=1e-12)  # Eq 2
    assert np.allclose(rate2, params.r2 / (2 * params.d2) * (w[:, 2] - w[:, 3]), atol=1e-12)
    xa = kin.axis_velocities(params, q, xv)  # Eq 8, then Eq 4
    eq4 = (xa[:, 1] * np.cos(q[:, 3]) - xa[:, 0] * np.sin(q[:, 3])) / params.s1
    assert np.allclose(rate1, eq4, atol=1e-12)


def test_dead_reckoning_rate_inverts_wheel_speeds(params, rng):
    q, xv = random_states(rng, 40)
    assert np.allclose(kin.platform_velocity(params, q, kin.wheel_speeds(params, q, xv)), xv, atol=1e-13)  # Eq 6


def test_rigid_platform_condition_eq_7(params, rng):
    q, xv = random_states(rng, 20)
    xa = kin.axis_velocities(params, q, xv)
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    assert np.allclose(xa[:, 0] * c + xa[:, 1] * s, xa[:, 2] * c + xa[:, 3] * s, atol=1e-13)


def test_batch_equals_single_robot(params, rng):
    q, xv = random_states(rng, 7)
    batch = kin.wheel_speeds(params, q, xv)
    for i in range(7):
        assert np.array_equal(batch[i], kin.wheel_speeds(params, q[i], xv[i])) or np.allclose(
            batch[i], kin.wheel_speeds(params, q[i], xv[i]), rtol=0, atol=1e-15)
    grid = kin.wheel_speeds(params, q.reshape(7, 1, 5).repeat(2, 1), xv.reshape(7, 1, 3).repeat(2, 1))
    assert grid.shape == (7, 2, 4)


def test_per_robot_parameters(rng):
    q, xv = random_states(rng, 3)
    fleet = [RobotParams(), RobotParams(r1=0.06, d2=0.15), RobotParams(L1=0.5)]
    stacked = kin.stack_params(fleet)
    out = kin.wheel_speeds(stacked, q, xv)
    for i, p in enumerate(fleet):
        assert np.allclose(out[i], kin.wheel_speeds(p, q[i], xv[i]), atol=1e-14)


def test_wrong_shapes_are_rejected(params):
    with pytest.raises(ValueError, match="shape"):
        kin.wheel_speeds(params, np.zeros(4), np.zeros(3))
