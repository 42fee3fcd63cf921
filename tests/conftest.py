"""Shared fixtures: robots are loaded once per session (they are immutable)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from ocr.robots import ROBOTS, load_robot

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
BUILTINS = sorted(ROBOTS)


@cache
def robot(name: str, **kwargs):
    """A cached robot model (RobotModel is frozen; each user makes its own data)."""
    return load_robot(name, **kwargs)


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)
