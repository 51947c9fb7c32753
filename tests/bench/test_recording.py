"""``omnitwin bench --only recording`` reports every figure it promises, each from a real
measurement (a small one here: the figures themselves are the bench's, not the test's)."""

from __future__ import annotations

import math

import pytest

from twin.bench import recording

pytestmark = pytest.mark.timeout(120)


def test_every_recording_figure_is_measured() -> None:
    figures: dict[str, tuple[float, str]] = {}

    def report(name: str, value: float, unit: str) -> None:
        figures[name] = (value, unit)

    recording._encoders(report, (1,), quick=True)
    recording._sizes(report, (1,), 2.0)
    recording._loop(report, (1,), 0.5)
    assert len(figures) == 2 + 3 + 4
    assert all(math.isfinite(v) and v > 0 for name, (v, _) in figures.items() if "overruns" not in name)
    size = {label: v for name, (v, _) in figures.items() if "file size" in name
            for label in ("JSON channels only", "with the Foxglove channels", "ROS 2 bag") if label in name}
    assert size["JSON channels only"] < size["with the Foxglove channels"]  # the extra channels cost bytes
    assert all(unit == "B" for name, (_, unit) in figures.items() if "file size" in name)
