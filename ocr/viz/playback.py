"""Checks of a run before it is played: its samples fit the robot and can be shown, and an HTML
recording's frame count is bounded before anything is allocated."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ocr.exceptions import VisualizationError

if TYPE_CHECKING:
    from ocr.robots import RobotModel
    from ocr.sim import SimResult

__all__ = ["MAX_FRAMES", "check_frames", "check_playback"]

MAX_FRAMES = 20_000
"""Most animation frames in an HTML recording (11 minutes at 30 fps)."""


def check_playback(robot: RobotModel, result: SimResult, fps: float, speed: float) -> None:
    """Validate playback settings and that a :class:`~ocr.sim.SimResult` fits the robot.

    Raises:
        VisualizationError: speed or fps not positive, no samples, or shapes that do not fit.
    """
    if not (np.isfinite(speed) and speed > 0):
        raise VisualizationError(f"playback speed {speed!r} must be a positive number; "
                                 "give e.g. --speed 0.5")
    if not (np.isfinite(fps) and fps > 0):
        raise VisualizationError(f"frame rate {fps!r} must be a positive number, e.g. 30")
    t = np.asarray(result.t)
    if t.ndim != 1 or len(t) < 1:
        raise VisualizationError(f"the result has times of shape {t.shape}, not (K,) with K >= "
                                 "1; run a longer simulation (or rerun a tampered one)")
    pose_d = getattr(result, "pose_d", None)  # orientation and pose tasks: the target frames
    name, desired, width = ("x_d", result.x_d, robot.m) if pose_d is None else \
        ("pose_d", np.asarray(pose_d), 12)
    if result.q.shape[1:] != (robot.nq,) or desired.shape[1:] != (width,):
        raise VisualizationError(
            f"the result has q of shape {result.q.shape} and {name} of {desired.shape}, not "
            f"(K, {robot.nq}) and (K, {width}) for {robot.name}; pass the robot the run used")
    finite = {key: bool(np.isfinite(np.asarray(value, dtype=float)).all())
              for key, value in (("t", t), ("q", result.q), (name, desired))}
    if not all(finite.values()):
        bad = ", ".join(name for name, ok in finite.items() if not ok)
        raise VisualizationError(f"the result's {bad} hold NaN or infinite values, which cannot "
                                 "be shown; rerun the experiment")
    if len(t) > 1 and not bool(np.all(np.diff(t) >= 0)):
        raise VisualizationError("the result's times go backwards; rerun the experiment")


def check_frames(t: np.ndarray, fps: float, speed: float) -> int:
    """The number of animation frames of a recording, checked against :data:`MAX_FRAMES`
    before anything is allocated.

    Raises:
        VisualizationError: too many frames (the slowest speed allowed is named).
    """
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    frames = duration / speed * fps + 1
    if not frames <= MAX_FRAMES:
        slowest = duration * fps / (MAX_FRAMES - 1)
        raise VisualizationError(f"--speed {speed:g} makes a recording of {frames:.3g} frames "
                                 f"({duration:g} s at {fps:g} fps); at most {MAX_FRAMES} are "
                                 f"written: give --speed {slowest:.3g} or more")
    return int(frames)
