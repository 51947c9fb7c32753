"""The bench's Zenoh section runs real servers: the secure-against-open comparison reports
every figure it names, from samples of both profiles (what the figures are is not asserted:
timings come from ``omnitwin bench``, never from tests)."""

from __future__ import annotations

import math

from twin.bench import network


def test_the_secure_profile_is_measured_beside_the_open_one():
    figures: list[tuple[str, float, str]] = []
    network._secure_against_open(lambda name, value, unit: figures.append((name, value, unit)), seconds=0.6, rounds=2)
    names = [name for name, _, _ in figures]
    for what in ("latency of state", "command round trip"):
        for q in ("p50", "p99"):
            for profile in ("open", "secure"):
                assert sum(what in n and q in n and f"{profile} profile" in n for n in names) == 1, (what, q, profile)
    for name, value, unit in figures:
        assert unit == "ms" and math.isfinite(value) and value > 0, (name, value)
        samples = int(name.split("(")[1].split()[0])
        assert samples > 0, name
