"""Shared fixtures: Table 1 parameters and reproducible random states."""

from __future__ import annotations

import numpy as np
import pytest

from twin.model.params import RobotParams


@pytest.fixture
def params() -> RobotParams:
    return RobotParams()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20010501)


def random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n random poses (n, 5) over full turns and velocities (n, 3) up to about 1 m/s, 2 rad/s."""
    q = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-np.pi, np.pi, (n, 3))])
    xv = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-2, 2, n)])
    return q, xv
