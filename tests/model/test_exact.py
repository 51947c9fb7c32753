"""ExactModel, the first-principles plant: its agreements with the paper's model, its own
consistency, and an independent Newton-Euler solve of the seven bodies it is built from."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests.conftest import random_states
from twin import sim
from twin.model import exact, trajectory
from twin.model import kinematics as kin
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.exact import ExactModel, _exact_inertia
from twin.model.models import MODELS, make_model
from twin.model.paper import PaperModel
from twin.model.params import RobotParams


def _random_torques(rng, n):
    return rng.normal(scale=0.3, size=(n, 4))


# -- agreement with the paper's model where it is exact -----------------------------------


def test_registered_as_exact(params):
    assert MODELS["exact"] is ExactModel
    assert isinstance(make_model("exact", params), ExactModel)


def test_equals_paper_model_at_zero_velocity(params, rng):
    q, _ = random_states(rng, 300)
    rest = np.zeros((300, 3))
    u = _random_torques(rng, 300)
    a = rng.normal(size=(300, 3))
    exact, paper = ExactModel(params), PaperModel(params)
    assert np.allclose(exact.forward(q, rest, u), paper.forward(q, rest, u), rtol=0, atol=1e-13)
    assert np.allclose(exact.inverse(q, rest, a), paper.inverse(q, rest, a), rtol=0, atol=1e-13)
    for i in range(5):  # one robot, float path
        assert np.allclose(exact.forward(q[i], rest[i], u[i]), paper.forward(q[i], rest[i], u[i]), rtol=0, atol=1e-13)
        assert np.allclose(exact.inverse(q[i], rest[i], a[i]), paper.inverse(q[i], rest[i], a[i]), rtol=0, atol=1e-13)


def test_differs_from_paper_model_by_the_dropped_caster_terms(params, rng):
    """Exact minus paper = M^-1 (h_paper - h_exact), and h_exact - h_paper is, per caster, the
    force -m_i sg_i phi_i'^2 along Xi and m_i sg_i phi_i' vX_i / s_i along Yi at the steering
    axis (docs/exact-model.md): the velocity-product terms of the c.g. that Eqs 10-14 drop."""
    q, xv = random_states(rng, 100)
    u = _random_torques(rng, 100)
    exact, paper = ExactModel(params), PaperModel(params)
    gap = exact.forward(q, xv, u) - paper.forward(q, xv, u)
    assert np.abs(gap).max() > 0.1  # at speed the models differ
    f = kin.caster_frame_velocities(np, params, q[:, 2], q[:, 3], q[:, 4], xv[:, 0], xv[:, 1], xv[:, 2])
    B_star = kin.B_star(params, q[:, 2])
    dh = np.zeros((100, 3))
    for i, (m, sg, s, c, n, vX, vY) in enumerate(((params.m1, params.sg1, params.s1, *f[2:6]),
                                                 (params.m2, params.sg2, params.s2, *f[6:10]))):
        om = vY / s
        fX, fY = -m * sg * om**2, m * sg * om * vX / s  # caster frame
        world = np.stack([c * fX - n * fY, n * fX + c * fY], -1)
        dh += np.einsum("nji,nj->ni", B_star[:, 2 * i:2 * i + 2, :], world)  # E f_i = B*_i^T f_i
    M = exact.mass_matrix(q)
    assert np.allclose(np.einsum("nij,nj->ni", M, gap), -dh, rtol=0, atol=1e-11)


# -- the exact model's own consistency ----------------------------------------------------


def test_forward_of_inverse_is_identity(params, rng):
    q, xv = random_states(rng, 300)
    a = rng.normal(size=(300, 3))
    model = ExactModel(params)
    assert np.allclose(model.forward(q, xv, model.inverse(q, xv, a)), a, rtol=0, atol=1e-12)
    for i in range(10):
        assert np.allclose(model.forward(q[i], xv[i], model.inverse(q[i], xv[i], a[i])), a[i], rtol=0, atol=1e-12)


def test_batch_equals_per_robot(params, rng):
    q, xv = random_states(rng, 12)
    u = _random_torques(rng, 12)
    a = rng.normal(size=(12, 3))
    model = ExactModel(params)
    forward, inverse = model.forward(q, xv, u), model.inverse(q, xv, a)
    for i in range(12):
        assert np.allclose(forward[i], model.forward(q[i], xv[i], u[i]), rtol=0, atol=1e-14)
        assert np.allclose(inverse[i], model.inverse(q[i], xv[i], a[i]), rtol=0, atol=1e-14)
    grid = (q.reshape(3, 4, 5), xv.reshape(3, 4, 3), u.reshape(3, 4, 4))
    assert model.forward(*grid).shape == (3, 4, 3)
    assert model.constraint_forces(*grid).lateral.shape == (3, 4, 2)


def test_per_robot_parameters_match_individual_models(rng):
    fleet = [RobotParams(), RobotParams(m=40.0, I=6.0, sg1=0.03), RobotParams(k1=1.0, k2=1.0, s1=0.09, m2=9.0)]
    q, xv = random_states(rng, 3)
    u = _random_torques(rng, 3)
    batch = ExactModel(fleet)
    out, energy = batch.forward(q, xv, u), batch.kinetic_energy(q, xv)
    for i, p in enumerate(fleet):
        assert np.allclose(out[i], ExactModel(p).forward(q[i], xv[i], u[i]), rtol=0, atol=1e-14)
        assert np.isclose(energy[i], ExactModel(p).kinetic_energy(q[i], xv[i]), rtol=1e-14)


def test_equations_of_motion_M_h_J(params, rng):
    """M xv' + h = J^T K u with M symmetric positive definite, J = A^-1 B* (Eq 9), and the
    drives' power J^T K u . xv = sum_j k u_j w_j."""
    q, xv = random_states(rng, 50)
    u = _random_torques(rng, 50)
    model = ExactModel(params)
    M, h, JtK = model.mass_matrix(q), model.bias(q, xv), model.input_matrix(q)
    assert np.array_equal(M, np.swapaxes(M, -1, -2))
    assert np.linalg.eigvalsh(M).min() > 0
    a = model.forward(q, xv, u)
    assert np.allclose(np.einsum("nij,nj->ni", M, a) + h, np.einsum("nij,nj->ni", JtK, u), rtol=0, atol=1e-12)
    K = np.diag([params.k1, params.k1, params.k2, params.k2])
    J = kin.A_inv(params, q[:, 3], q[:, 4]) @ kin.B_star(params, q[:, 2])
    assert np.allclose(JtK, np.swapaxes(J, -1, -2) @ K, rtol=0, atol=1e-12)
    w = kin.wheel_speeds(params, q, xv)
    assert np.allclose(np.einsum("nij,nj,ni->n", JtK, u, xv), (u * w) @ np.diag(K), rtol=0, atol=1e-12)
    assert model.mass_matrix(q[0]).shape == (3, 3) and model.input_matrix(q[0]).shape == (3, 4)


def test_kinetic_energy_of_the_bodies_is_the_mass_matrix_quadratic_form(params, rng):
    q, xv = random_states(rng, 40)
    model = ExactModel(params)
    quadratic = 0.5 * np.einsum("ni,nij,nj->n", xv, model.mass_matrix(q), xv)
    assert np.allclose(model.kinetic_energy(q, xv), quadratic, rtol=1e-13, atol=0)
    assert np.shape(model.kinetic_energy(q[0], xv[0])) == ()


def test_what_the_paper_drops_does_no_work(params, rng):
    """xv . (h_exact - h_paper) = 0: the dropped terms are gyroscopic, so the paper's model
    conserves the same kinetic energy too; the energy test below cannot tell the two apart,
    while the Newton-Euler test can."""
    q, xv = random_states(rng, 100)
    exact, paper = ExactModel(params), PaperModel(params)
    M = exact.mass_matrix(q)
    h_paper = -np.einsum("nij,nj->ni", M, paper.forward(q, xv, np.zeros((100, 4))))
    dh = exact.bias(q, xv) - h_paper
    assert np.abs(dh).max() > 1.0
    assert np.allclose(np.einsum("ni,ni->n", xv, dh), 0.0, rtol=0, atol=1e-11)


# -- an independent check: Newton-Euler of the seven bodies as one linear system ----------


def _k_cross(v):
    """k x v for a planar vector v."""
    return np.array([-v[1], v[0]])


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def newton_euler(p: RobotParams, q, xv, u):
    """Solve the platform, both caster assemblies and the four wheels' spins by Newton-Euler,
    with the pin forces, wheel traction and lateral ground forces as unknowns.

    Written in world vectors, without the model's caster-frame algebra. Unknowns (23):
    platform a (2), alpha (1); per caster c.g. acceleration (2), phi_i'' (1); wheel spin
    accelerations (4); pin forces on the platform, world (4); traction along Xi per wheel (4);
    lateral force along Yi per wheel pair (2). Returns a dict of the solved parts.
    """
    x, y, phi, phi1, phi2 = q
    vx, vy, wz = xv
    X = np.array([math.cos(phi), math.sin(phi)])
    P, vP = np.array([x, y]), np.array([vx, vy])
    A, b = np.zeros((23, 23)), np.zeros(23)
    ia, ialpha = [0, 1], 2
    rows = iter(range(23))
    pins = []
    casters = ((p.L1, phi1, p.m1, p.I1, p.Iw1, p.r1, p.d1, p.s1, p.sg1, p.k1, u[:2]),
               (-p.L2, phi2, p.m2, p.I2, p.Iw2, p.r2, p.d2, p.s2, p.sg2, p.k2, u[2:]))
    for i, (arm, phi_i, m, I, Iw, r, d, s, sg, k, ui) in enumerate(casters):
        ig, ial, iw = [3 + 3 * i, 4 + 3 * i], 5 + 3 * i, [9 + 2 * i, 10 + 2 * i]
        iF, it, il = [13 + 2 * i, 14 + 2 * i], [17 + 2 * i, 18 + 2 * i], 21 + i
        Xi = np.array([math.cos(phi_i), math.sin(phi_i)])
        Yi = _k_cross(Xi)
        arm_vec = arm * X  # platform c.g. to steering axis
        axis = P + arm_vec
        v_axis = vP + wz * _k_cross(arm_vec)
        om = Yi @ v_axis / s  # the axle does not slide sideways
        g = axis - (s - sg) * Xi  # caster c.g.
        axle = axis - s * Xi
        wheels = (axle - d * Yi, axle + d * Yi)  # right, left
        v_g = v_axis + om * _k_cross(g - axis)
        pins.append((arm_vec, iF))
        # Caster translation: m a_g = -F_i + (t_r + t_l) Xi + lambda Yi.
        for j in range(2):
            row = next(rows)
            A[row, ig[j]], A[row, iF[j]] = m, 1.0
            A[row, it[0]] = A[row, it[1]] = -Xi[j]
            A[row, il] = -Yi[j]
        # Caster rotation about its c.g.: pin force -F_i at the axis, ground forces at the wheels.
        row = next(rows)
        A[row, ial] = I
        ra = axis - g
        A[row, iF[1]] += ra[0]
        A[row, iF[0]] -= ra[1]  # - (ra x F)
        A[row, il] -= _cross(axle - g, Yi)
        for j, w in enumerate(wheels):
            A[row, it[j]] -= _cross(w - g, Xi)
        # Wheel spin: Iw w' = k u - r t.
        for j in range(2):
            row = next(rows)
            A[row, iw[j]], A[row, it[j]], b[row] = Iw, r, k * ui[j]
        # Pin: the axis accelerates alike as a point of the platform and of the caster.
        for j in range(2):
            row = next(rows)
            A[row, ia[j]], A[row, ialpha] = 1.0, _k_cross(arm_vec)[j]
            A[row, ig[j]], A[row, ial] = -1.0, -_k_cross(ra)[j]
            b[row] = wz**2 * arm_vec[j] - om**2 * ra[j]
        # No lateral slip, differentiated: d/dt (Yi . v_axle) = Yi . a_axle - om Xi . v_axle = 0.
        row = next(rows)
        rm = axle - g
        v_axle = v_g + om * _k_cross(rm)
        A[row, ig[0]], A[row, ig[1]], A[row, ial] = Yi[0], Yi[1], Yi @ _k_cross(rm)
        b[row] = om**2 * (Yi @ rm) + om * (Xi @ v_axle)
        # Rolling, differentiated: d/dt (Xi . v_wheel) = Xi . a_wheel + om Yi . v_wheel = r w'.
        for j, w in enumerate(wheels):
            row = next(rows)
            rc = w - g
            v_c = v_g + om * _k_cross(rc)
            A[row, ig[0]], A[row, ig[1]], A[row, ial] = Xi[0], Xi[1], Xi @ _k_cross(rc)
            A[row, iw[j]] = -r
            b[row] = om**2 * (Xi @ rc) - om * (Yi @ v_c)
    # Platform: m a = F_1 + F_2, I alpha = sum of arm x F_i.
    for j in range(2):
        row = next(rows)
        A[row, ia[j]] = p.m
        for _, iF in pins:
            A[row, iF[j]] = -1.0
    row = next(rows)
    A[row, ialpha] = p.I
    for arm_vec, iF in pins:
        A[row, iF[1]] -= arm_vec[0]
        A[row, iF[0]] += arm_vec[1]
    assert next(rows, None) is None
    z = np.linalg.solve(A, b)
    return {"xv_dd": z[:3], "joint": z[13:17], "traction": z[17:21], "lateral": z[21:23]}


def test_constraint_forces_and_accelerations_match_newton_euler(params, rng):
    q, xv = random_states(rng, 20)
    u = _random_torques(rng, 20)
    model, paper = ExactModel(params), PaperModel(params)
    forces = model.constraint_forces(q, xv, u)
    worst_paper = 0.0
    for i in range(20):
        ne = newton_euler(params, q[i], xv[i], u[i])
        for name, value in ne.items():
            assert np.allclose(getattr(forces, name)[i], value, rtol=0, atol=1e-11), name
        assert np.allclose(model.forward(q[i], xv[i], u[i]), ne["xv_dd"], rtol=0, atol=1e-12)
        worst_paper = max(worst_paper, np.abs(paper.forward(q[i], xv[i], u[i]) - ne["xv_dd"]).max())
    assert worst_paper > 0.1  # the check sees the paper model's error


def test_inverse_satisfies_eq_29_on_the_true_pin_reactions(params, rng):
    """The inverse's torques, put through Newton-Euler, give the asked acceleration and pin
    reactions with equal components along the platform's X axis (Eq 29)."""
    q, xv = random_states(rng, 20)
    a = rng.normal(size=(20, 3))
    model = ExactModel(params)
    u = model.inverse(q, xv, a)
    for i in range(20):
        ne = newton_euler(params, q[i], xv[i], u[i])
        assert np.allclose(ne["xv_dd"], a[i], rtol=0, atol=1e-12)
        X = np.array([math.cos(q[i, 2]), math.sin(q[i, 2])])
        f = ne["joint"]
        assert abs(f[:2] @ X - f[2:] @ X) < 1e-11


def test_newton_euler_check_sees_a_wrong_caster_mass(params, rng):
    """The check is sharp: a model of a slightly different caster fails it."""
    q, xv = random_states(rng, 5)
    u = _random_torques(rng, 5)
    wrong = ExactModel(params.replace(sg1=params.sg1 * 1.01))
    errors = [np.abs(wrong.forward(q[i], xv[i], u[i]) - newton_euler(params, q[i], xv[i], u[i])["xv_dd"]).max()
              for i in range(5)]
    assert max(errors) > 1e-4


# -- energy with u = 0 --------------------------------------------------------------------


def _coast(plant, q0, xv0, seconds, period=0.01, substeps=2, backend="auto"):
    """Integrate with zero torques by twin.sim's RK4; the kinetic energy every 10 periods."""
    s = sim.Simulation(plant, ResolvedAccelerationController(plant), trajectory.Table3(), q0, xv0,
                       period=period, substeps=substeps, backend=backend)
    exact = ExactModel(plant.params)
    energies = [exact.kinetic_energy(q0, xv0)]
    for k in range(round(seconds / period)):
        s.advance((0.0, 0.0, 0.0, 0.0))
        if k % 10 == 9:
            y = s.state
            energies.append(exact.kinetic_energy(y[:5], y[5:8]))
    return np.array(energies), s.state


@pytest.mark.timeout(60)
def test_kinetic_energy_is_conserved_with_zero_torques(params):
    """200 s of coasting (RK4, h = 5 ms): the casters swing round many times while the
    kinetic energy stays put to about 1e-10 (this run: relative drift 2e-10 on the machine
    used to write it)."""
    q0, xv0 = np.array([0.0, 0.0, 0.3, 2.0, -1.0]), np.array([0.3, -0.2, 0.6])
    energies, final = _coast(ExactModel(params), q0, xv0, 200.0)
    drift = np.abs(energies / energies[0] - 1).max()
    assert drift < 1e-8
    assert np.abs(final[3:5] - q0[3:5]).max() > 2 * np.pi  # it did go somewhere


def _missing_coriolis(k, aX, aY, om, vX, vY):
    """The caster's inertia without the c.g.'s Coriolis term along Yi: not a machine (energy leaks)."""
    QX, QY, alpha = _exact_inertia(k, aX, aY, om, vX, vY)
    return QX, QY - k.msg_s * om * vX, alpha  # m sg phi_i' vX / s


def test_energy_check_sees_a_missing_term(params, monkeypatch):
    monkeypatch.setattr(exact, "_exact_inertia", _missing_coriolis)  # the Python kernels read it at call time
    q0, xv0 = np.array([0.0, 0.0, 0.3, 2.0, -1.0]), np.array([0.3, -0.2, 0.6])
    energies, _ = _coast(ExactModel(params), q0, xv0, 20.0, backend="python")
    assert np.abs(energies / energies[0] - 1).max() > 1e-3


def test_kinetic_energy_is_conserved_by_solve_ivp(params):
    model = ExactModel(params)
    y0 = [0.0, 0.0, -0.5, 1.0, 2.5, -0.4, 0.25, -0.9, 0.0, 0.0, 0.0, 0.0]
    sol = solve_ivp(lambda t, y: model.rates(math, list(y), (0.0, 0.0, 0.0, 0.0)), (0.0, 30.0), y0,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=False)
    energies = model.kinetic_energy(sol.y[:5].T, sol.y[5:8].T)
    assert np.abs(energies / energies[0] - 1).max() < 1e-10  # this run: 1.1e-12


# -- Eq 36 in continuous time with the exact controller on the exact plant ----------------


def closed_form_error(kp, kv, e0, de0, t):
    """Solution of e'' + Kv e' + Kp e = 0 per axis (Eq 36), from e(0) and e'(0); shape t.shape + (3,)."""
    out = []
    for a, b, x0, v0 in zip(kp, kv, e0, de0):
        disc = b * b - 4 * a
        if abs(disc) < 1e-12:  # critically damped
            lam = -b / 2
            out.append((x0 + (v0 - lam * x0) * t) * np.exp(lam * t))
        elif disc > 0:
            r1, r2 = (-b + math.sqrt(disc)) / 2, (-b - math.sqrt(disc)) / 2
            c1 = (v0 - r2 * x0) / (r1 - r2)
            out.append(c1 * np.exp(r1 * t) + (x0 - c1) * np.exp(r2 * t))
        else:
            sigma, omega = -b / 2, math.sqrt(-disc) / 2
            out.append(np.exp(sigma * t) * (x0 * np.cos(omega * t) + (v0 - sigma * x0) / omega * np.sin(omega * t)))
    return np.stack(out, -1)


def _eq36_deviation(params, controller, period):
    """Max |e(t) - Eq 36's e(t)| per axis over 1.5 s of Table 3 at four times its speed, the
    robot starting off the path, moving, its casters across its motion."""
    kp, kv = (4.0, 1.69, 9.0), (2.0, 2.6, 8.0)  # under-, critically and over-damped axes
    traj = trajectory.TimeScaled(trajectory.Table3(), 4.0)
    q0, xv0 = np.array([0.05, -0.04, 0.1, 2.5, -2.0]), np.array([0.3, -0.2, 0.8])
    ctrl = ResolvedAccelerationController(make_model(controller, params), Gains(kp, kv))
    # Eq 36 is the ideal drive's: no torque limit (starting off the path asks for several N m)
    s = sim.Simulation(ExactModel(params), ctrl, traj, q0, xv0, period=period, substeps=2, torque_limit=math.inf)
    run = sim.run(s, 1.5)
    d = traj.sample(0.0)
    predicted = closed_form_error(kp, kv, d.position - q0[:3], d.velocity - xv0, run.t)
    assert np.abs(predicted).max() > 0.05
    return np.abs(run.e - predicted).max(axis=0)


@pytest.mark.timeout(60)
def test_eq_36_holds_in_continuous_time_for_the_exact_controller_on_the_exact_plant(params):
    """At T = 1e-4 s the error follows Eq 36 to about 3e-5 (the zero-order hold's), and
    doubling T doubles the deviation: it vanishes as T -> 0. The paper's controller on the
    same plant misses Eq 36 by millimetres and centiradians, whatever T."""
    fine = _eq36_deviation(params, "exact", 1e-4)
    coarse = _eq36_deviation(params, "exact", 2e-4)
    assert fine.max() < 1e-4
    assert np.all((1.8 < coarse / fine) & (coarse / fine < 2.2))
    paper = _eq36_deviation(params, "paper", 1e-4)
    assert paper.max() > 50 * fine.max()
