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

_PR_CAPBSET_DROP = 24
_DAC_CAPABILITIES = (1, 2, 3)
"""CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH and CAP_FOWNER: what lets root ignore permission bits."""


def demote_to_nobody() -> None:
    """``preexec_fn`` of a subprocess that must run as the unprivileged user."""
    os.setgroups([])
    os.setgid(NOBODY)
    os.setuid(NOBODY)


def drop_dac_capabilities() -> None:
    """``preexec_fn`` that keeps root's uid but drops the capabilities that override permission
    bits from the bounding set: the program then exec'd gets none of them, so a 0555 folder is
    read-only to it as to any user, while the interpreter under a 0700 home stays reachable."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for cap in _DAC_CAPABILITIES:
        if libc.prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) refused")


def _honours_permissions(preexec) -> str:
    """'' when a subprocess started with ``preexec`` runs this checkout's ocr and is refused a
    write into a read-only folder; otherwise why not, in one line."""
    import subprocess
    import sys
    import tempfile

    folder = tempfile.mkdtemp(prefix="ocr-probe-", dir="/tmp")
    try:
        os.chmod(folder, 0o755)
        locked = os.path.join(folder, "ro")
        os.mkdir(locked, 0o555)
        os.chmod(locked, 0o555)
        code = (f"import sys; sys.path.insert(0, {str(REPO)!r}); import ocr\n"
                f"try:\n    open({os.path.join(locked, 'x')!r}, 'w')\n"
                "except PermissionError:\n    sys.exit(0)\nsys.exit(3)")
        try:
            done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                  preexec_fn=preexec, cwd="/", timeout=120)
        except (OSError, subprocess.SubprocessError) as exc:
            return f"cannot start it ({exc})"
        if done.returncode == 3:
            return "it could write into a 0555 folder"
        if done.returncode != 0:
            lines = done.stderr.strip().splitlines()
            return f"it cannot run {sys.executable} ({lines[-1] if lines else done.returncode})"
        return ""
    finally:
        os.chmod(os.path.join(folder, "ro"), 0o755)
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session")
def unprivileged():
    """The ``preexec_fn`` of a subprocess for which permission bits hold, as they do for a user.

    Not root: permissions already hold (``None``). Root: the unprivileged user (uid 65534) when
    it can reach this interpreter and checkout (``.ci/run`` opens their folders), else root
    without the capabilities that override permissions (a venv under a 0700 home). The choice is
    checked by a real write into a read-only folder; if neither works the test is skipped with
    the one-line reason (a container without CAP_SETPCAP, say), except under CI, where it fails.
    """
    if os.geteuid() != 0:
        why = _honours_permissions(None)
        if why:
            pytest.fail(f"as uid {os.geteuid()}, {why}")
        return None
    reasons = []
    for label, preexec in (("uid 65534", demote_to_nobody),
                           ("root without CAP_DAC_OVERRIDE", drop_dac_capabilities)):
        why = _honours_permissions(preexec)
        if not why:
            return preexec
        reasons.append(f"as {label}, {why}")
    why = "no subprocess that honours permission bits: " + "; ".join(reasons)
    if os.environ.get("CI"):  # CI can always arrange one (.ci/run opens the folders): a failure
        pytest.fail(why)
    pytest.skip(why)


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


@pytest.fixture
def compiled():
    """Skip when the compiled extension is absent (a source checkout, a failed compile); fail
    instead under CI, which builds it (tests/test_compiled*.py)."""
    from ocr.backend import compiled_status

    ok, why = compiled_status()
    if not ok:
        if os.environ.get("CI"):
            pytest.fail(f"CI builds the compiled backend, but it is absent: {why}")
        pytest.skip(f"compiled backend absent: {why}")
