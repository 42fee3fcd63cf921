"""Shared fixtures: robots are loaded once per session (they are immutable)."""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

import pytest

from ocr.robots import ROBOTS, load_robot

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
BUILTINS = sorted(ROBOTS)


@cache
def robot(name: str, **kwargs):
    """A cached robot model (RobotModel is frozen; each user makes its own data). Panda with
    free fingers warns that its mimic joint moves independently: expected here."""
    import warnings

    from ocr.robots.urdf_limits import URDFWarning

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=URDFWarning, message=".*mimics")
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


NOBODY = 65534
"""uid and gid of the unprivileged user that read-only cases run as (root ignores permissions)."""


def demote_to_nobody() -> None:
    """``preexec_fn`` of a subprocess that must run as the unprivileged user."""
    os.setgroups([])
    os.setgid(NOBODY)
    os.setuid(NOBODY)


@pytest.fixture(scope="session")
def unprivileged():
    """Check that this interpreter and checkout can run as the unprivileged user, and return
    the ``preexec_fn`` that demotes a subprocess. Fails (never skips) with the way out when the
    interpreter's folders are closed to other users (``.ci/run`` opens them)."""
    if os.geteuid() != 0:
        pytest.fail("read-only cases need root to demote a subprocess to an unprivileged user")
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(REPO)!r})"
                           "; import ocr"], capture_output=True, text=True,
                          preexec_fn=demote_to_nobody, cwd="/")
    if done.returncode != 0:
        pytest.fail(f"{sys.executable} and {REPO} must be readable by an unprivileged user "
                    "(uid 65534); open their parent folders with `chmod o+x` as .ci/run does: "
                    f"{done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ''}")
    return demote_to_nobody


@pytest.fixture
def open_tmp():
    """A temporary folder that the unprivileged user can enter and write (pytest's own
    ``tmp_path`` sits under a folder only its owner may enter)."""
    import shutil
    import tempfile

    folder = tempfile.mkdtemp(prefix="ocr-test-", dir="/tmp")
    os.chmod(folder, 0o777)
    yield Path(folder)
    for root, dirs, _files in os.walk(folder):
        for d in dirs:
            os.chmod(os.path.join(root, d), 0o777)
    shutil.rmtree(folder, ignore_errors=True)
