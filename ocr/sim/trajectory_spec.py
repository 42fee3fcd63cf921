"""Trajectories from configuration tables: ``{"type": "circle", "radius": 0.05, ...}``.

Unknown types and keys are refused with the closest valid one suggested.
"""

from __future__ import annotations

import numpy as np

from ocr.exceptions import TrajectoryError
from ocr.keys import suggest
from ocr.sim.trajectories import (
    Circle,
    Constant,
    FigureEight,
    MinimumJerk,
    PaperSine,
    TaskTrajectory,
    TiltedCircle,
    _vector,
)

__all__ = ["TRAJECTORY_TYPES", "make_trajectory"]


_KEYS: dict[str, tuple[str, ...]] = {
    "paper": ("x0", "y_offset", "amplitude", "omega"),
    "circle": ("center", "radius", "omega", "plane", "normal", "phase"),
    "figure8": ("center", "size", "omega", "plane"),
    "minjerk": ("waypoints", "durations", "duration", "hold", "relative"),
    "constant": ("x", "relative"),
}
TRAJECTORY_TYPES: tuple[str, ...] = tuple(_KEYS)
"""Names accepted as ``type`` by :func:`make_trajectory`."""


def make_trajectory(spec: dict, m: int, x_home: np.ndarray) -> TaskTrajectory:
    """Build a trajectory from a table ``{"type": ..., **params}``.

    Types and keys (defaults in brackets): ``paper`` (m = 2): x0 [0.15], y_offset [-0.1],
    amplitude [0.1], omega [1]; ``circle``: center [x_home], radius [0.05], omega [1], normal
    (a tilted plane, 3 task axes) or
    plane [[0, 1]], phase [0]; ``figure8``: center [x_home], size [0.05], omega [1],
    plane [[0, 1]]; ``minjerk``: waypoints (k, m), durations (k - 1) or duration (total),
    hold [0], relative [false: waypoints are offsets from x_home when true]; ``constant``:
    x [x_home], relative [false].

    Args:
        spec: The table.
        m: Number of task axes of the robot.
        x_home: Task position at the home configuration [m], of shape (m,).

    Raises:
        TrajectoryError: unknown type or key (with the closest valid one), bad values.
    """
    params = dict(spec)
    kind = str(params.pop("type", "")).strip().lower()
    if kind not in _KEYS:
        what = f"unknown trajectory type {kind!r}" if kind else "the trajectory has no type"
        raise TrajectoryError(f"{what}; {suggest(kind, TRAJECTORY_TYPES)}")
    for key in params:
        if key not in _KEYS[kind]:
            raise TrajectoryError(f"unknown key {key!r} for a {kind} trajectory; "
                                  f"{suggest(str(key), _KEYS[kind])}")
    home = _vector(x_home, "x_home", m)
    get = params.get
    if kind == "paper":
        if m != 2:
            raise TrajectoryError(f"the paper trajectory is for 2 task axes but the task has {m}; "
                                  "choose axes such as xz, or another trajectory type")
        return PaperSine(get("x0", 0.15), get("y_offset", -0.1), get("amplitude", 0.1),
                         get("omega", 1.0))
    if kind in ("circle", "figure8"):
        center = _vector(get("center", home), "center", m)
        if kind == "circle" and "normal" in params:
            if "plane" in params:
                raise TrajectoryError("a circle takes plane (two task axes) or normal (a tilted "
                                      "plane of a 3-axis task), not both")
            if m != 3:
                raise TrajectoryError(f"a circle with a normal needs 3 task axes (xyz), the "
                                      f"task has {m}; give plane = [a, b] instead")
            return TiltedCircle(center, get("radius", 0.05), get("omega", 1.0), params["normal"],
                                get("phase", 0.0))
        if kind == "circle":
            return Circle(center, get("radius", 0.05), get("omega", 1.0), get("plane", (0, 1)),
                          get("phase", 0.0))
        return FigureEight(center, get("size", 0.05), get("omega", 1.0), get("plane", (0, 1)))
    relative = get("relative", False)
    if not isinstance(relative, bool):
        raise TrajectoryError(f"trajectory key 'relative' must be true or false, got {relative!r}")
    offset = home if relative else np.zeros(m)
    if kind == "constant":
        return Constant(_vector(get("x", np.zeros(m) if relative else home), "x", m) + offset)
    if "waypoints" not in params:
        raise TrajectoryError("a minjerk trajectory needs waypoints, e.g. "
                              "waypoints = [[0.1, 0.0], [0.2, 0.1]]")
    if ("durations" in params) == ("duration" in params):
        raise TrajectoryError("a minjerk trajectory needs exactly one of durations (one per "
                              "segment) or duration (total, split by distance)")
    try:
        points = np.array(get("waypoints"), dtype=float)
    except (TypeError, ValueError):
        points = np.zeros(0)
    if m == 1 and points.ndim == 1:
        points = points[:, None]
    if points.ndim != 2 or points.shape[1] != m:
        raise TrajectoryError(f"minjerk waypoints must be rows of {m} numbers, one per task "
                              f"axis; got {get('waypoints')!r}")
    timing = params["durations"] if "durations" in params else params["duration"]  # one of them
    return MinimumJerk(points + offset, timing, get("hold", 0.0))
