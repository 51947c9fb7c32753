"""``omnitwin bench --quick --only mujoco``: MuJoCo measured in the same run, ratios of what it printed."""

from __future__ import annotations

import math
import re
import subprocess
import sys

import mujoco  # the bench extra; CI installs it, so a missing MuJoCo fails here rather than skipping
import pytest

from twin.bench import against_mujoco, mujoco_robot


def _figures(text: str) -> dict[str, float]:
    """Each printed figure by its name (the bench's report lines: name, value, unit)."""
    out = {}
    for line in text.splitlines():
        match = re.fullmatch(r"(.+?)\s+(\S+) (ms|us|x|m)", line.rstrip())
        if match:
            out[match.group(1).strip()] = float(match.group(2))
    return out


@pytest.mark.timeout(120)
def test_quick_mujoco_section_measures_both_and_prints_the_ratios_of_its_own_medians():
    done = subprocess.run([sys.executable, "-m", "twin", "bench", "--quick", "--only", "mujoco"], capture_output=True,
                          text=True, timeout=110)
    assert done.returncode == 0, done.stderr
    assert "machine: " in done.stdout
    assert f"mujoco {mujoco.__version__}, step 5 ms" in done.stdout
    fig = _figures(done.stdout)
    one = "wall time per simulated second"
    twin, mj = fig[f"twin, one robot, a run per call: {one}"], fig[f"mujoco, one robot: {one}"]
    assert fig["ratio, one robot: mujoco / twin, a run per call"] == pytest.approx(mj / twin, rel=2e-3)
    fleet = against_mujoco.QUICK_FLEET
    per = "wall time per robot per simulated second"
    serial, mj1 = fig[f"twin, fleet, serial of {fleet}: {per}"], fig[f"mujoco, fleet, 1 thread of {fleet}: {per}"]
    assert fig[f"ratio, fleet of {fleet}, one thread each: mujoco / twin"] == pytest.approx(mj1 / serial, rel=2e-3)
    for name, value in fig.items():
        assert math.isfinite(value) and value > 0, name
    # Accuracy against 16 substeps: the twin's own integrator is far closer than MuJoCo's contacts.
    twin_error = fig["twin, open-loop replay of the reference's torques, 1 substep"]
    mujoco_error = fig["mujoco, open-loop replay of the reference's torques, 5 ms step"]
    assert twin_error < 1e-6 < mujoco_error < 1e-3


def test_without_mujoco_the_section_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    from twin.cli import main

    assert main(["bench", "--quick", "--only", "mujoco"]) == 0
    out = capsys.readouterr().out
    assert f"mujoco section skipped: {mujoco_robot.INSTALL_HINT}" in out
