"""The arithmetic floor of one robot-step of the compiled kernels (docs/performance.md).

Runs the kernels' own Python source (:func:`twin.sim.compiled._control_one` and
:func:`twin.sim.compiled._integrate_one`, the functions Numba compiles) for one robot of the
bench's case (Table 3, exact plant, the paper's controller, 1 RK4 substep) on a float type
that counts every operation it takes part in, then times sine and cosine compiled on this
machine. Operations between two constants of the model (a handful per call) are not counted.

    .venv/bin/python scripts/arithmetic_count.py
"""

from __future__ import annotations

import argparse
import collections
import math
import time
import types

import numba
import numpy as np

from twin import sim
from twin.sim import compiled

COUNT: collections.Counter = collections.Counter()
ARITHMETIC = ("add", "radd", "sub", "rsub", "mul", "rmul")


def _counted(op: str):
    def apply(a: float, b: float) -> Counted:
        COUNT[op] += 1
        return Counted(getattr(float, f"__{op}__")(a, b))
    return apply


class Counted(float):
    """A float that counts the arithmetic it takes part in (the result is Counted again)."""

    __add__, __radd__, __sub__, __rsub__ = (_counted(op) for op in ("add", "radd", "sub", "rsub"))
    __mul__, __rmul__, __truediv__, __rtruediv__ = (_counted(op) for op in ("mul", "rmul", "truediv", "rtruediv"))

    def __neg__(self) -> Counted:
        COUNT["neg"] += 1
        return Counted(-float(self))

    def __lt__(self, other: float) -> bool:
        COUNT["compare"] += 1
        return float(self) < other

    def __gt__(self, other: float) -> bool:
        COUNT["compare"] += 1
        return float(self) > other


def _trig(name: str):
    def apply(x: float) -> Counted:
        COUNT["trig"] += 1
        return Counted(getattr(math, name)(float(x)))
    return apply


def _plain(record: np.void) -> types.SimpleNamespace:
    """A constants record as nested namespaces of Python floats (so that Counted operands count)."""
    return types.SimpleNamespace(**{name: _plain(record[name]) if record.dtype[name].names else float(record[name])
                                    for name in record.dtype.names})


@numba.njit(error_model="numpy")
def _sin_cos(x0: float, n: int) -> float:
    total = 0.0
    for i in range(n):
        a = x0 + i * 1e-3
        total += math.cos(a) + math.sin(a)
    return total


def main() -> None:
    s = sim.build("table3", plant="exact")
    s.step(10)
    k = s._kernels
    y = np.array([Counted(v) for v in s._state_array()[:, 0]], dtype=object)
    d = np.array([Counted(v) for v in s._desired_span(s.k, 1)[0, :, 0]], dtype=object)
    kp, kv = (g[:, 0].copy() for g in s._gain_columns)
    u, e = np.empty(4, dtype=object), np.empty(3, dtype=object)
    work = np.empty((5, 12), dtype=object)  # RK4's scratch: k1 .. k4 and the stage state
    saved = compiled.math
    compiled.math = types.SimpleNamespace(cos=_trig("cos"), sin=_trig("sin"))  # this script's process only
    try:
        totals = collections.Counter()
        COUNT.clear()
        frames = compiled._control_one(k.controller, _plain(k.controller_constants[0]), y, d, kp, kv, 0.5, u, e)
        print(f"control (Eqs 33-35): {_line(COUNT)}")
        totals += COUNT
        COUNT.clear()
        compiled._integrate_one(k.plant, _plain(k.plant_constants[0]), y, u, 0.02, 1, frames, s._same_geometry, 0.5,
                                *work)
        print(f"plant, 1 RK4 substep (4 stages): {_line(COUNT)}")
        totals += COUNT
        assert all(isinstance(v, Counted) for v in y), "a value escaped the count"
        print(f"one robot-step: {_line(totals)}")
    finally:
        compiled.math = saved
    n = 2_000_000
    _sin_cos(0.1, 10)
    best = min(_timed(lambda: _sin_cos(0.1, n)) for _ in range(5))
    print(f"compiled sin or cos on this machine: {best / (2 * n) * 1e9:.1f} ns a call (best of 5)")


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _line(count: collections.Counter) -> str:
    arithmetic = sum(count[op] for op in (*ARITHMETIC, "neg"))
    return (f"{arithmetic} additions, subtractions, multiplications and negations, "
            f"{count['truediv'] + count['rtruediv']} divisions, {count['trig']} sines and cosines, "
            f"{count['compare']} comparisons")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    main()
