"""scripts/arithmetic_count.py counts what the kernels' source does per robot-step (docs/performance.md)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "arithmetic_count.py"


@pytest.mark.timeout(120)
def test_the_count_runs_on_the_kernels_source_and_finds_four_frames_of_trigonometry():
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=110)
    assert done.returncode == 0, done.stderr
    step = re.search(r"one robot-step: (\d+) additions.*?, (\d+) divisions, (\d+) sines and cosines", done.stdout)
    assert step, done.stdout
    operations, divisions, trig = (int(g) for g in step.groups())
    assert trig == 24  # 3 angles, a sine and a cosine each, at the controller's frame and 3 RK4 stages
    assert 500 < operations < 5000 and divisions > 0
    assert re.search(r"compiled sin or cos on this machine: [\d.]+ ns", done.stdout)
