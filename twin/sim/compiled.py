"""Compiled kernels for the simulator's hot loop: the same equations, compiled with Numba.

:mod:`twin.sim.simulation` steps a robot, or a fleet, through these kernels:

- :func:`control`: the resolved acceleration controller (Eqs 33-35) on its model, and
- :func:`integrate`: the plant's equations of motion over one period by RK4, one call of
  each per period when something outside needs the state between periods (the server);
- :func:`periods`: both, for n periods in one call (``simulate``, :func:`twin.sim.run`,
  ``Simulation.step(n)``), the Python around the kernels paid once per call instead of once
  per period; :func:`periods_parallel` is the same loop over robots spread over Numba's
  threads (fleets), each robot getting the same bits.

They add no equation of their own. Numba compiles the very functions that the Python and
NumPy paths run (:func:`twin.model.kinematics.frame_from_trig`, :func:`twin.model.control.reference_acceleration`,
:func:`twin.model.paper.paper_accelerations` and the rest, registered below), so the compiled path
is the same arithmetic in the same order, loop by loop over robots instead of array by array.

Model constants travel as a NumPy record array (:func:`constants`), one record when every
robot shares its parameters or one per robot. Compiled code is cached on disk, in a
directory named after the hash of the sources it is built from (``OMNITWIN_CACHE_DIR``, else
``$XDG_CACHE_HOME/omnitwin`` or ``~/.cache/omnitwin``; the temporary directory where those
cannot be written, see :func:`cache_dir`), so an edited model is never served from a stale
cache; the first use on a new machine compiles for some tens of seconds (30 s of CPU time
here), later processes load in well under a second. ``python -m twin.sim.compiled`` (run by
scripts/setup.sh) compiles ahead of time.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import shutil
import tempfile
import time
from dataclasses import fields
from pathlib import Path

import numba
import numpy as np
from numba.extending import register_jitable

from twin.model import control as _control
from twin.model import dynamics as _dynamics
from twin.model import exact as _exact
from twin.model import kinematics as _kinematics
from twin.model import paper as _paper
from twin.model.dynamics import Model
from twin.model.exact import ExactModel
from twin.model.paper import PaperModel
from twin.model.params import RobotParams

__all__ = ["CONSTANTS", "KINDS", "RECORD", "cache_dir", "constants", "control", "ensure_ready", "integrate", "kind",
           "periods", "periods_parallel", "warm_up"]

# Model classes the kernels know, by the integer that selects them inside compiled code.
# Subclasses are not compiled: they may override any method.
_PAPER, _EXACT = 0, 1
KINDS: dict[type[Model], int] = {PaperModel: _PAPER, ExactModel: _EXACT}
_log = logging.getLogger(__name__)

_GEOMETRY_FIELDS = ("L1", "L2", "d1", "d2", "r1", "r2", "s1", "s2")  # what Eqs 3, 4 and 8 need


def _record(cls: type) -> np.dtype:
    return np.dtype([(f.name, np.float64) for f in fields(cls)])


# One record of every constant of both models for one set of parameters: the steering and
# wheel geometry, the platform, and each caster in the paper's model and in the machine's.
CONSTANTS = np.dtype([
    ("geometry", np.dtype([(name, np.float64) for name in _GEOMETRY_FIELDS])),
    ("platform", _record(_paper._PaperPlatform)),
    ("paper1", _record(_paper._PaperCaster)),
    ("paper2", _record(_paper._PaperCaster)),
    ("exact1", _record(_exact._Caster)),
    ("exact2", _record(_exact._Caster)),
])


def kind(model: Model) -> int | None:
    """The kernel's code for this model, or None if the kernels do not know its class."""
    return KINDS.get(type(model))


def constants(model: Model) -> np.ndarray:
    """The model's constants as a record array of dtype :data:`CONSTANTS`: shape (1,) when
    its parameters are one :class:`~twin.model.params.RobotParams`, (N,) when they are per robot."""
    p = model.p
    platform, paper1, paper2 = _paper.paper_constants(p)
    exact1, exact2 = _exact.exact_constants(p)
    parts = {"geometry": p, "platform": platform, "paper1": paper1, "paper2": paper2, "exact1": exact1,
             "exact2": exact2}
    size = max(np.size(getattr(p, name)) for name in RobotParams.names())  # 1, or N robots
    out = np.zeros(size, dtype=CONSTANTS)
    for part, values in parts.items():
        for name in CONSTANTS[part].names:
            out[part][name] = getattr(values, name)
    return out


# The model's functions, compiled where compiled code calls them (and unchanged for Python).
for _fn in (
    _kinematics.frame_from_trig, _kinematics.wheel_rates_from_frame, _control.reference_acceleration,
    _dynamics.solve_symmetric3, _paper._paper_caster_terms, _paper.paper_accelerations,
    _paper._paper_caster_torques, _paper.paper_torques, _exact._exact_inertia, _exact._exact_geometry,
    _exact._exact_add_caster, _exact.exact_equations, _exact.exact_accelerations,
    _exact._exact_caster_torques, _exact.exact_torques,
):
    register_jitable(_fn)


def cache_dir() -> Path | None:
    """Where compiled kernels are kept: a directory per hash of the sources they come from, or
    None when no candidate can be written (then every process compiles them in memory).

    Candidates, in order: ``$OMNITWIN_CACHE_DIR`` (else ``$XDG_CACHE_HOME/omnitwin`` or
    ``~/.cache/omnitwin``), then ``omnitwin-<uid>`` in the temporary directory. Numba keeps a
    cache only where it can write, so a candidate that holds kernels but cannot be written (a
    read-only root, a cache built for another user) seeds the first writable one: its files are
    copied there, and the process loads them instead of compiling.
    """
    digest = hashlib.sha256()
    for module in (_kinematics, _control, _dynamics, _paper, _exact):
        digest.update(Path(module.__file__).read_bytes())
    digest.update(Path(__file__).read_bytes())
    digest.update(f"{numba.__version__} {np.__version__}".encode())
    name = f"numba-{digest.hexdigest()[:16]}"
    seed = None
    for base in _cache_bases():
        path = base / name
        if _writable(path):
            if seed is not None and not _holds_kernels(path):
                _seed(seed, path)
            return path
        if seed is None and _holds_kernels(path):
            seed = path
    return None


def _seed(seed: Path, path: Path) -> None:
    """Copy the kernels of ``seed`` into the empty directory ``path``, whole or not at all: into
    a directory beside it, renamed onto it (a process starting at the same moment finds
    either no kernels, and compiles, or all of them)."""
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}-", dir=path.parent))
    try:
        shutil.copytree(seed, staging, dirs_exist_ok=True)
        os.replace(staging, path)  # onto the empty directory; fails if another process filled it first
    except OSError as exc:
        if not _holds_kernels(path):
            _log.warning("could not copy the compiled kernels from %s to %s: %s", seed, path, exc)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _holds_kernels(path: Path) -> bool:
    try:
        return path.is_dir() and any(path.rglob("*.nbi"))
    except OSError:  # not ours to read
        return False


def _cache_bases() -> list[Path]:
    if os.environ.get("OMNITWIN_CACHE_DIR"):
        bases = [Path(os.environ["OMNITWIN_CACHE_DIR"])]
    else:
        try:
            bases = [Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "omnitwin"]
        except RuntimeError:  # no home directory known
            bases = []
    try:
        bases.append(Path(tempfile.gettempdir()) / f"omnitwin-{os.getuid()}")
    except FileNotFoundError:  # no writable temporary directory either (a read-only root)
        pass
    return bases


def _writable(path: Path) -> bool:
    """True if ``path`` is (or can be made) a directory this process can create files in."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


@register_jitable
def _frame(K, y):
    return _kinematics.frame_from_trig(K.geometry, math.cos(y[2]), math.sin(y[2]), math.cos(y[3]), math.sin(y[3]),
                                       math.cos(y[4]), math.sin(y[4]), y[5], y[6], y[7])


@register_jitable
def _rates(plant, K, f, y, u, out):
    """Model.rates: the 12 state derivatives into ``out``; f is :func:`_frame` at y."""
    wz = y[7]
    if plant == _PAPER:
        ax, ay, az = _paper.paper_accelerations(K.platform, K.paper1, K.paper2, f, wz, u[0], u[1], u[2], u[3])
    else:
        ax, ay, az = _exact.exact_accelerations(K.platform, K.exact1, K.exact2, f, wz, u[0], u[1], u[2], u[3])
    w = _kinematics.wheel_rates_from_frame(K.geometry, f[4], f[5], f[8], f[9])
    out[0], out[1], out[2] = y[5], y[6], wz
    out[3], out[4] = f[5] * (1 / K.geometry.s1), f[9] * (1 / K.geometry.s2)
    out[5], out[6], out[7] = ax, ay, az
    out[8], out[9], out[10], out[11] = w


@register_jitable(inline="always")
def _control_one(model, K, y, d, kp, kv, limit, u, e):
    """Eqs 33-35 for one robot at state y: torques into u (clamped to +-limit), error into e;
    returns the caster frames at y for K's steering axes."""
    err, a = _control.reference_acceleration(y, d[0:3], d[3:6], d[6:9], kp, kv)
    f = _frame(K, y)
    if model == _PAPER:
        torques = _paper.paper_torques(K.platform, K.paper1, K.paper2, f, y[7], a[0], a[1], a[2])
    else:
        torques = _exact.exact_torques(K.platform, K.exact1, K.exact2, f, y[7], a[0], a[1], a[2])
    for j in range(4):
        u[j] = min(max(torques[j], -limit), limit)
    e[0], e[1], e[2] = err
    return f


@register_jitable
def _integrate_one(plant, K, y, u, h, n, f0, first, limit, k1, k2, k3, k4, stage):
    """n RK4 steps of h [s] of one robot's state y, in place, torques u held (clamped to
    +-limit in place); f0: the plant's caster frames at y, used for the first stage if
    ``first``; k1 .. k4, stage: (12,) scratch (the four stages and the stage state)."""
    for j in range(4):
        u[j] = min(max(u[j], -limit), limit)
    for step in range(n):  # twin.sim._rk4, term by term
        f = f0 if first and step == 0 else _frame(K, y)
        _rates(plant, K, f, y, u, k1)
        for j in range(12):
            stage[j] = y[j] + 0.5 * h * k1[j]
        _rates(plant, K, _frame(K, stage), stage, u, k2)
        for j in range(12):
            stage[j] = y[j] + 0.5 * h * k2[j]
        _rates(plant, K, _frame(K, stage), stage, u, k3)
        for j in range(12):
            stage[j] = y[j] + h * k3[j]
        _rates(plant, K, _frame(K, stage), stage, u, k4)
        for j in range(12):
            y[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])


@register_jitable
def _robot_periods(i, plant, Kps, model, Kcs, Y, D, KP, KV, h, substeps, limit, same, out):
    """Robot i's n = D.shape[0] periods of :func:`_periods_serial` (its column of Y, D, KP,
    KV, out and its constants, or the shared ones when they have one)."""
    n, record = D.shape[0], out.shape[0] > 0
    Kp = Kps[0 if Kps.shape[0] == 1 else i]
    Kc = Kcs[0 if Kcs.shape[0] == 1 else i]
    kp = KP[:, 0 if KP.shape[1] == 1 else i]
    kv = KV[:, 0 if KV.shape[1] == 1 else i]
    di = 0 if D.shape[2] == 1 else i
    k1, k2, k3, k4, stage = np.empty(12), np.empty(12), np.empty(12), np.empty(12), np.empty(12)
    y, u, e = Y[:, i].copy(), np.empty(4), np.empty(3)
    for k in range(n):
        f = _control_one(model, Kc, y, D[k, :, di], kp, kv, limit, u, e)
        if record:
            fp = f if same else _frame(Kp, y)
            w = _kinematics.wheel_rates_from_frame(Kp.geometry, fp[4], fp[5], fp[8], fp[9])
            for j in range(12):
                out[k, j, i] = y[j]
            for j in range(4):
                out[k, 12 + j, i] = w[j]
                out[k, 16 + j, i] = u[j]
            for j in range(3):
                out[k, 20 + j, i] = e[j]
        _integrate_one(plant, Kp, y, u, h, substeps, f, same, limit, k1, k2, k3, k4, stage)
    Y[:, i] = y


def _periods_serial(plant, Kps, model, Kcs, Y, D, KP, KV, h, substeps, limit, same, out):
    """n = D.shape[0] sampling periods of control (Eqs 33-35) and plant (RK4) for every robot,
    in place: the same arithmetic, in the same order, as :func:`control` then
    :func:`integrate` once per period.

    plant, model: :data:`KINDS` codes; Kps, Kcs: their :func:`constants`, (1,) or (N,); Y: state
    (12, N); D: desired values (n, 9, 1) or (n, 9, N) [pose; velocity; acceleration] at each
    instant; KP, KV: gains (3, 1) or (3, N); h: RK4 step [s], ``substeps`` per period; ``same``:
    the controller's steering axes are the plant's (its caster frames serve the first RK4
    stage). out: (n, 23, N) receives at each instant, before its period is
    stepped, y (12), wheel rates w (4) [rad/s], torques u (4) [N m] and error e (3) (its first
    dimension 0: nothing is recorded).
    """
    for i in range(Y.shape[1]):
        _robot_periods(i, plant, Kps, model, Kcs, Y, D, KP, KV, h, substeps, limit, same, out)


def _periods_parallel(plant, Kps, model, Kcs, Y, D, KP, KV, h, substeps, limit, same, out):
    """:func:`_periods_serial` with the loop over robots spread over Numba's threads. Robots are
    independent and each runs the same code on its own column, so each gets the same bits."""
    for i in numba.prange(Y.shape[1]):
        _robot_periods(np.int64(i), plant, Kps, model, Kcs, Y, D, KP, KV, h, substeps, limit, same, out)


RECORD = 23
"""Values :func:`periods` records per robot and instant: y (12), w (4), u (4), e (3)."""


_CACHE = cache_dir()  # found once, for the decorators below
if _CACHE is None:
    _log.warning("no writable directory for the simulator's compiled kernels (a read-only file system?): "
                 "they compile in memory at every start; set OMNITWIN_CACHE_DIR, or mount a tmpfs on /tmp")


def _jit(fn, parallel=False):
    return numba.njit(cache=_CACHE is not None, error_model="numpy", nogil=True, parallel=parallel)(fn)


_saved_cache_dir = numba.config.CACHE_DIR
if _CACHE is not None:
    numba.config.CACHE_DIR = str(_CACHE)  # read by the decorators below
try:
    @_jit
    def integrate(plant, Ks, Y, U, h, n, F, first, limit):
        """Advance every robot n RK4 steps of h [s] with its torques held, in place.

        plant: :data:`KINDS` code; Ks: :func:`constants` of the plant, (1,) or (N,); Y: state
        (12, N) [q, xv, wheel angles]; U: torques (4, 1) or (4, N) [N m], each clamped to
        +-``limit`` (the drives' limit); F (10, N): the plant's caster frames at Y (from
        :func:`control`), used for the first stage if ``first``.
        """
        y, k1, k2, k3, k4, stage = np.empty(12), np.empty(12), np.empty(12), np.empty(12), np.empty(12), np.empty(12)
        u = np.empty(4)
        for i in range(Y.shape[1]):
            K = Ks[0 if Ks.shape[0] == 1 else i]
            y[:] = Y[:, i]
            u[:] = U[:, 0 if U.shape[1] == 1 else i]
            c = i if first else 0  # without ``first``, F may be a placeholder of one column
            f = (F[0, c], F[1, c], F[2, c], F[3, c], F[4, c], F[5, c], F[6, c], F[7, c], F[8, c], F[9, c])
            _integrate_one(plant, K, y, u, h, n, f, first, limit, k1, k2, k3, k4, stage)
            Y[:, i] = y

    @_jit
    def control(model, Ks, Y, D, KP, KV, U, E, F, limit):
        """Resolved acceleration control (Eqs 33-35) for every robot, into U (4, N) and E (3, N);
        the torques as the drives deliver them, clamped to +-``limit``.

        model: :data:`KINDS` code of the controller's model; Ks: its :func:`constants`; Y: state
        (12, N); D: desired pose, velocity, acceleration (9, 1) or (9, N); KP, KV: gains (3, 1)
        or (3, N). F (10, N) receives the caster frames at Y for the model's steering axes
        (the plant's too, when it has the same L1 and L2: :func:`integrate` then reuses them).
        """
        u, e = np.empty(4), np.empty(3)
        for i in range(Y.shape[1]):
            K = Ks[0 if Ks.shape[0] == 1 else i]
            d = D[:, 0 if D.shape[1] == 1 else i]
            kp = KP[:, 0 if KP.shape[1] == 1 else i]
            kv = KV[:, 0 if KV.shape[1] == 1 else i]
            f = _control_one(model, K, Y[:, i], d, kp, kv, limit, u, e)
            for j in range(10):
                F[j, i] = f[j]
            for j in range(4):
                U[j, i] = u[j]
            for j in range(3):
                E[j, i] = e[j]

    periods = _jit(_periods_serial)
    periods_parallel = _jit(_periods_parallel, parallel=True)
finally:
    numba.config.CACHE_DIR = _saved_cache_dir


_ready = False


def ensure_ready() -> None:
    """:func:`warm_up` once per process, so that no step pays for loading or compiling."""
    global _ready
    if not _ready:
        if _CACHE is not None and not _holds_kernels(_CACHE):
            _log.info("compiling the simulator's kernels for this machine, once (some seconds); cache in %s", _CACHE)
        warm_up()
        _ready = True


def warm_up() -> float:
    """Compile (or load from the cache) every kernel for the argument types :mod:`twin.sim`
    passes; returns the seconds it took."""
    start = time.perf_counter()
    Ks = constants(PaperModel())
    Y = np.zeros((12, 1))
    one = np.ones((3, 1))
    F = np.empty((10, 1))
    for code in KINDS.values():
        control(code, Ks, Y, np.zeros((9, 1)), one, one, np.empty((4, 1)), np.empty((3, 1)), F, 0.5)
        integrate(code, Ks, Y, np.zeros((4, 1)), 0.02, 1, F, True, 0.5)
        for kernel in (periods, periods_parallel):
            for same in (True, False):
                kernel(code, Ks, code, Ks, Y, np.zeros((1, 9, 1)), one, one, 0.02, 1, 0.5, same,
                       np.empty((1, RECORD, 1)))
    return time.perf_counter() - start


if __name__ == "__main__":
    print(f"twin.sim.compiled: kernels ready in {warm_up():.1f} s (cache {_CACHE or 'none: compiled in memory'})")
