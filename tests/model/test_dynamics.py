import numpy as np
import pytest

from tests.conftest import random_states
from twin.model import kinematics as kin
from twin.model import reference as ref
from twin.model.models import make_model
from twin.model.paper import PaperModel
from twin.model.params import RobotParams

K26 = RobotParams()  # Table 1, k1 = k2 = 2.6: docs/model.md section 8's conditions

WORKED = [  # docs/model.md section 8: q, xv, u, forward(u), a, inverse(a)
    (
        [-0.961029974338, -1.44687960814, -0.908256553315, -3.11003640017, 0.808046181924], [0, 0, 0],
        [0.0536720969119, 0.0618350014801, -0.0795017456147, 0.0300030946287],
        [-0.0386050501569, -0.108684796057, -0.0830199433073],
        [-0.160270159216, 0.0266798829743, -0.126162378172],
        [0.0398175683488, 0.0406866893058, 0.0224114269111, -0.0377896390271],
    ),
    (
        [2.75724189428, 0.59255287452, 2.09167616099, 2.38724177427, 0.377274653627],
        [0.0820319650603, -0.121091471239, -0.779954516124],
        [0.101740506564, -0.0130686380189, 0.0241453615093, -0.177822856165],
        [-0.77417054178, 0.0770062112223, 0.507869212428],
        [-0.0532055865687, 0.0300811851315, -0.0239503504835],
        [-0.0549652382074, 0.20285900171, -0.0402684439386, 0.103527814124],
    ),
]


@pytest.mark.parametrize("q,xv,u,acc,a,torque", WORKED)
def test_worked_values_of_model_md(q, xv, u, acc, a, torque):
    model = PaperModel(K26)
    assert np.allclose(model.forward(np.array(q), np.array(xv), np.array(u)), acc, rtol=0, atol=1e-11)
    assert np.allclose(model.inverse(np.array(q), np.array(xv), np.array(a)), torque, rtol=0, atol=1e-11)


def test_E_times_E_star_is_identity_and_eq_29_holds(params, rng):
    phi = rng.uniform(-np.pi, np.pi, 50)
    E_star = ref.E_star(params, phi)
    assert np.allclose(ref.E(params, phi) @ E_star, np.eye(3), atol=1e-14)
    F = rng.normal(size=(50, 3, 1))
    f = (E_star @ F)[..., 0]  # Eq 30 applied to arbitrary platform forces
    c, s = np.cos(phi), np.sin(phi)
    assert np.allclose(f[:, 0] * c + f[:, 1] * s, f[:, 2] * c + f[:, 3] * s, atol=1e-14)  # Eq 29


def test_D_and_Dinv_are_inverse(params, rng):
    phi1, phi2 = rng.uniform(-np.pi, np.pi, (2, 20))
    assert np.allclose(ref.Dinv(params, phi1, phi2) @ ref.D(params, phi1, phi2), np.eye(4), atol=1e-13)


def test_closed_form_equals_the_papers_matrices(params, rng):
    q, xv = random_states(rng, 64)
    u = rng.normal(scale=0.2, size=(64, 4))
    a = rng.normal(scale=0.5, size=(64, 3))
    model = PaperModel(params)
    assert np.allclose(model.forward(q, xv, u), ref.reference_forward(params, q, xv, u), rtol=1e-12, atol=1e-12)
    assert np.allclose(model.inverse(q, xv, a), ref.reference_inverse(params, q, xv, a), rtol=1e-12, atol=1e-12)


def test_H1_is_R_times_G2(params, rng):
    q, xv = random_states(rng, 10)
    R = np.diag([params.r1, params.r1, params.r2, params.r2])
    assert np.allclose(ref.H1(params, q, xv), R @ ref.G2(params, q, xv), atol=1e-13)


def test_forward_of_inverse_is_identity(params, rng):
    q, xv = random_states(rng, 200)
    a = rng.normal(scale=1.0, size=(200, 3))
    model = PaperModel(params)
    assert np.allclose(model.forward(q, xv, model.inverse(q, xv, a)), a, rtol=0, atol=1e-12)
    for i in range(5):  # one robot at a time, on the float path
        assert np.allclose(model.forward(q[i], xv[i], model.inverse(q[i], xv[i], a[i])), a[i], rtol=0, atol=1e-12)


def _xg(params, q, xv):
    """xg = F B* xv (Eq 24): per caster [Xi-velocity of the c.g., phi_i'], shape (..., 4)."""
    f = kin.caster_frame_velocities(np, params, q[..., 2], q[..., 3], q[..., 4], xv[..., 0], xv[..., 1], xv[..., 2])
    return np.stack([f[4], f[5] / params.s1, f[8], f[9] / params.s2], -1)


def test_inverse_torques_give_forces_obeying_eq_20_and_eq_29(params, rng):
    """Steering-axis forces implied by the inverse model's torques (Eqs 21, 26) move the
    platform as Eq 20 says and have equal platform-X components (Eq 29)."""
    q, xv = random_states(rng, 30)
    a = rng.normal(size=(30, 3))
    u = PaperModel(params).inverse(q, xv, a)
    rate1, rate2 = kin.caster_rates(params, q, xv)
    q_dot = np.column_stack([xv, rate1, rate2])
    h = 1e-6  # central differences along the motion for w' and xg' (Eqs 25, 27)
    forward, backward = (q + h * q_dot, xv + h * a), (q - h * q_dot, xv - h * a)
    w_dot = (kin.wheel_speeds(params, *forward) - kin.wheel_speeds(params, *backward)) / (2 * h)
    xg_dot = (_xg(params, *forward) - _xg(params, *backward)) / (2 * h)
    Iw = np.diag([params.Iw1, params.Iw1, params.Iw2, params.Iw2])
    R = np.diag([params.r1, params.r1, params.r2, params.r2])
    K = np.diag([params.k1, params.k1, params.k2, params.k2])
    f_w = np.linalg.solve(R, K @ u[..., None] - Iw @ w_dot[..., None])  # Eq 26
    f = (ref.Dinv(params, q[:, 3], q[:, 4]) @ (f_w - ref.C(params) @ xg_dot[..., None]))[..., 0]  # Eq 21
    M = np.diag([params.m, params.m, params.I])
    assert np.allclose((ref.E(params, q[:, 2]) @ f[..., None])[..., 0], a @ M, atol=1e-7)  # Eq 20
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    assert np.allclose(f[:, 0] * c + f[:, 1] * s, f[:, 2] * c + f[:, 3] * s, atol=1e-7)  # Eq 29


def test_batch_equals_per_robot(params, rng):
    q, xv = random_states(rng, 9)
    u = rng.normal(scale=0.1, size=(9, 4))
    model = PaperModel(params)
    batch = model.forward(q, xv, u)
    single = np.array([model.forward(q[i], xv[i], u[i]) for i in range(9)])
    assert np.allclose(batch, single, rtol=0, atol=1e-14)
    assert model.forward(q.reshape(3, 3, 5), xv.reshape(3, 3, 3), u.reshape(3, 3, 4)).shape == (3, 3, 3)


def test_per_robot_parameters_match_individual_models(rng):
    fleet = [RobotParams(), RobotParams(m=40.0, I=6.0), RobotParams(k1=1.0, k2=1.0, s1=0.09)]
    q, xv = random_states(rng, 3)
    u = rng.normal(scale=0.1, size=(3, 4))
    out = PaperModel(fleet).forward(q, xv, u)
    for i, p in enumerate(fleet):
        assert np.allclose(out[i], PaperModel(p).forward(q[i], xv[i], u[i]), rtol=0, atol=1e-14)


def test_bad_shapes_and_unknown_model():
    model = PaperModel()
    with pytest.raises(ValueError, match="u must have shape"):
        model.forward(np.zeros(5), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="unknown model 'mujoco'"):
        make_model("mujoco")
