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


@cache
def paper_circle_run(duration: float = 1.0):
    """PID with gravity compensation on paper-arm, one lap of a 5 cm circle per 2 s (for the
    visualisation tests: the arm visibly moves)."""
    import numpy as np

    from ocr.control import CartesianPID, PIDGains
    from ocr.kinematics import TaskKinematics
    from ocr.sim import Plant, simulate
    from ocr.sim.trajectories import Circle

    arm = robot("paper-arm")
    kin = TaskKinematics(arm)
    x_home = kin.position(arm.q_home)
    circle = Circle(x_home + np.array([0.05, 0.0]), 0.05, np.pi, phase=np.pi)
    ctrl = CartesianPID(arm, PIDGains.create(2, kp=800, kd=40), sample_time=2e-3,
                        gravity_compensation=True)
    res = simulate(Plant(arm.model), ctrl, circle, duration, arm.q_home,
                   task_position=kin.position)
    res.meta.update(robot="paper-arm", frame=arm.frame, axes=arm.axes, lock={}, locked=[])
    return arm, res
