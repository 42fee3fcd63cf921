"""Desired task motions on the robot's m task axes, with exact analytic derivatives.

Every trajectory is a callable ``t [s] → Target(x (m,), xd (m,), xdd (m,))`` in metres, m/s and
m/s². :func:`ocr.sim.trajectory_spec.make_trajectory` builds one from a TOML-like table such
as ``{"type": "circle", "radius": 0.05}``.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ocr.control.base import Target
from ocr.exceptions import TrajectoryError

__all__ = ["Circle", "Constant", "FigureEight", "FunctionTrajectory", "MinimumJerk", "PaperSine",
           "TaskTrajectory", "TiltedCircle"]


def _vector(value, name: str, m: int | None = None) -> np.ndarray:
    """A finite float vector (of m entries when m is given)."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TrajectoryError(f"trajectory {name} {value!r} is not a list of numbers") from None
    if m is not None and arr.shape != (m,):
        raise TrajectoryError(f"trajectory {name} has {arr.size} entries but the task has {m} "
                              "axes; give one value per task axis")
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"trajectory {name} has a non-finite entry: {arr.tolist()}")
    return arr


def _number(value, name: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        num = float(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"trajectory {name} {value!r} is not a number") from None
    if not np.isfinite(num) or (positive and num <= 0) or (nonnegative and num < 0):
        need = "> 0" if positive else ">= 0" if nonnegative else "finite"
        raise TrajectoryError(f"trajectory {name} must be {need}, got {value!r}")
    return num


class TaskTrajectory(abc.ABC):
    """A desired motion of the m task axes.

    Attributes:
        m: Number of task axes.
    """

    m: int

    @abc.abstractmethod
    def __call__(self, t: float) -> Target:
        """Desired position [m], velocity [m/s] and acceleration [m/s²], each (m,), at t [s]."""

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at K times [s], each of shape (K, m)."""
        targets = [self(float(t)) for t in np.asarray(times, dtype=float).reshape(-1)]
        x, xd, xdd = (np.array([getattr(tg, f) for tg in targets]).reshape(-1, self.m)
                      for f in ("x", "xd", "xdd"))
        return x, xd, xdd

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v.tolist() if isinstance(v, np.ndarray) else v!r}"
                           for k, v in vars(self).items() if not k.startswith("_") and k != "m")
        return f"{type(self).__name__}({fields})"


class PaperSine(TaskTrajectory):
    """The paper's (16): ``x = x0``, ``y = amplitude sin(omega t) + y_offset`` (m = 2).

    The paper's y is the second task axis (world z for the planar arms on axes ``xz``).

    Args:
        x0: Constant first-axis position [m].
        y_offset: Offset of the second axis [m].
        amplitude: Amplitude of the sine [m].
        omega: Angular frequency [rad/s].
    """

    m = 2

    def __init__(self, x0: float = 0.15, y_offset: float = -0.1, amplitude: float = 0.1,
                 omega: float = 1.0) -> None:
        self.x0, self.y_offset = _number(x0, "x0"), _number(y_offset, "y_offset")
        self.amplitude, self.omega = _number(amplitude, "amplitude"), _number(omega, "omega")

    def __call__(self, t: float) -> Target:
        a, w = self.amplitude, self.omega
        s, c = np.sin(w * t), np.cos(w * t)
        return Target(np.array([self.x0, a * s + self.y_offset]), np.array([0.0, a * w * c]),
                      np.array([0.0, -a * w * w * s]))

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`__call__` at K times [s], vectorised (equal to it up to numpy's vectorised
        sin and cos, within an ulp or so)."""
        t = np.asarray(times, dtype=float).reshape(-1)
        a, w = self.amplitude, self.omega
        s, c = np.sin(w * t), np.cos(w * t)
        zero = np.zeros_like(t)
        return (np.stack([np.full_like(t, self.x0), a * s + self.y_offset], axis=1),
                np.stack([zero, a * w * c], axis=1), np.stack([zero, -a * w * w * s], axis=1))


def _plane(plane: Sequence[int], m: int, what: str) -> tuple[int, int]:
    if m < 2:
        raise TrajectoryError(f"a {what} needs at least 2 task axes but this task has {m}; "
                              "use a minjerk or constant trajectory on one axis")
    try:
        a, b = (int(i) for i in plane)
    except (TypeError, ValueError):
        a = b = -1
    if a == b or not (0 <= a < m and 0 <= b < m):
        raise TrajectoryError(f"{what} plane {plane!r} must be two different task-axis indices "
                              f"in 0..{m - 1}, e.g. [0, 1]")
    return a, b


class _PlanarCurve(TaskTrajectory):
    """A curve in the plane of task axes (a, b) about a centre; the other axes stay put."""

    def __init__(self, center: ArrayLike, plane: Sequence[int], what: str) -> None:
        self.center = _vector(center, "center")
        self.m = self.center.size
        self.plane = _plane(plane, self.m, what)

    @abc.abstractmethod
    def _curve(self, t: float) -> np.ndarray:
        """Rows (offset, velocity, acceleration), columns (axis a, axis b), of shape (3, 2)."""

    def __call__(self, t: float) -> Target:
        rows = self._curve(t)
        a, b = self.plane
        out = [self.center.copy(), np.zeros(self.m), np.zeros(self.m)]
        for vec, row in zip(out, rows, strict=True):
            vec[a] += row[0]
            vec[b] += row[1]
        return Target(*out)

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`__call__` at K times [s], vectorised (``_curve`` takes an array of times and
        gives rows of shape (3, 2, K); equal to the scalar calls up to numpy's vectorised sin
        and cos, within an ulp or so)."""
        t = np.asarray(times, dtype=float).reshape(-1)
        rows = self._curve(t)  # type: ignore[arg-type]
        a, b = self.plane
        out = (np.tile(self.center, (t.size, 1)), np.zeros((t.size, self.m)),
               np.zeros((t.size, self.m)))
        for arr, row in zip(out, rows, strict=True):
            arr[:, a] += row[0]
            arr[:, b] += row[1]
        return out


class Circle(_PlanarCurve):
    """``x = center + radius (cos(ωt + φ) e_a + sin(ωt + φ) e_b)`` in the plane of axes a, b.

    Args:
        center: Centre [m], of shape (m,), m >= 2.
        radius: Radius [m], > 0.
        omega: Angular rate [rad/s] (negative turns the other way).
        plane: Indices (a, b) of the two task axes spanned.
        phase: Phase φ [rad]; with 0 the motion starts at ``center + radius e_a``.
    """

    def __init__(self, center: ArrayLike, radius: float, omega: float,
                 plane: Sequence[int] = (0, 1),
                 phase: float = 0.0) -> None:
        super().__init__(center, plane, "circle")
        self.radius = _number(radius, "radius", positive=True)
        self.omega, self.phase = _number(omega, "omega"), _number(phase, "phase")

    def _curve(self, t: float) -> np.ndarray:
        r, w = self.radius, self.omega
        c, s = np.cos(w * t + self.phase), np.sin(w * t + self.phase)
        return np.array([[r * c, r * s], [-r * w * s, r * w * c], [-r * w * w * c, -r * w * w * s]])


class TiltedCircle(TaskTrajectory):
    """A circle in any plane of a 3-axis task: ``x = c + r (cos(ωt + φ) u + sin(ωt + φ) w)``.

    ``u`` is the world x axis projected on the plane (the y axis if x is nearly normal to it)
    and ``w = n × u``, so that the circle turns counter-clockwise about the normal n.

    Args:
        center: Centre [m], of shape (3,).
        radius: Radius [m], > 0.
        omega: Angular rate [rad/s].
        normal: Normal of the plane, of shape (3,), non-zero.
        phase: Phase φ [rad]; with 0 the motion starts at ``center + radius u``.
    """

    def __init__(self, center: ArrayLike, radius: float, omega: float, normal: ArrayLike,
                 phase: float = 0.0
                 ) -> None:
        self.center = _vector(center, "center", 3)
        self.m = 3
        n = _vector(normal, "normal", 3)
        if np.linalg.norm(n) < 1e-12:
            raise TrajectoryError("circle normal must be a non-zero 3-vector, e.g. [0, 1, 1]")
        n = n / np.linalg.norm(n)
        seed = np.eye(3)[0] if abs(n[0]) < 0.9 else np.eye(3)[1]
        u = seed - (seed @ n) * n
        self.u = u / np.linalg.norm(u)
        self.w = np.cross(n, self.u)
        self.normal = n
        self.radius = _number(radius, "radius", positive=True)
        self.omega, self.phase = _number(omega, "omega"), _number(phase, "phase")

    def __call__(self, t: float) -> Target:
        r, om = self.radius, self.omega
        c, s = np.cos(om * t + self.phase), np.sin(om * t + self.phase)
        u, w = self.u, self.w
        return Target(self.center + r * (c * u + s * w), r * om * (-s * u + c * w),
                      -r * om * om * (c * u + s * w))


class FigureEight(_PlanarCurve):
    """Lissajous 1:2 curve ``x_a = c_a + a sin(ωt)``, ``x_b = c_b + (a/2) sin(2ωt)``.

    Args:
        center: Centre (and start) [m], of shape (m,), m >= 2.
        size: Half-width a along axis a [m], > 0 (the height is a/2 along axis b).
        omega: Angular rate [rad/s] of one lap.
        plane: Indices (a, b) of the two task axes spanned.
    """

    def __init__(self, center: ArrayLike, size: float, omega: float,
                 plane: Sequence[int] = (0, 1)) -> None:
        super().__init__(center, plane, "figure eight")
        self.size, self.omega = _number(size, "size", positive=True), _number(omega, "omega")

    def _curve(self, t: float) -> np.ndarray:
        a, w = self.size, self.omega
        s1, c1, s2, c2 = np.sin(w * t), np.cos(w * t), np.sin(2 * w * t), np.cos(2 * w * t)
        return np.array([[a * s1, 0.5 * a * s2], [a * w * c1, a * w * c2],
                         [-a * w * w * s1, -2 * a * w * w * s2]])


class MinimumJerk(TaskTrajectory):
    """Quintic minimum-jerk moves through waypoints, at rest at each one, then the last held.

    Segment i is ``p_i + (p_{i+1} - p_i) s(τ)``, ``s = 10τ³ - 15τ⁴ + 6τ⁵``,
    ``τ = (t - t_i) / T_i``: zero velocity and acceleration at every waypoint.

    Args:
        waypoints: Positions [m], of shape (k, m), k >= 2.
        durations: Segment durations [s], of shape (k - 1,), each > 0; or one total duration
            [s] split over the segments in proportion to their lengths.
        hold: Dwell [s] at each waypoint before leaving it (and at the last before
            :attr:`duration` ends).

    Attributes:
        duration: ``sum(durations) + k * hold`` [s]; the last waypoint is held after it too.
    """

    def __init__(self, waypoints: ArrayLike, durations: ArrayLike, hold: float = 0.0) -> None:
        try:
            points = np.array(waypoints, dtype=float)
        except (TypeError, ValueError):
            raise TrajectoryError("minjerk waypoints must be a (k, m) array of numbers") from None
        if points.ndim == 1:
            points = points[:, None]
        if points.ndim != 2 or points.shape[0] < 2 or not np.all(np.isfinite(points)):
            raise TrajectoryError(f"minjerk waypoints must be a finite (k, m) array with k >= 2, "
                                  f"got shape {points.shape}; give at least a start and an end")
        self.waypoints, self.m = points, points.shape[1]
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        if np.ndim(durations) == 0:
            total = _number(durations, "duration", positive=True)
            if lengths.sum() == 0:
                raise TrajectoryError("minjerk waypoints are all the same point; give distinct "
                                      "waypoints or use a constant trajectory")
            seg = total * lengths / lengths.sum()
        else:
            seg = _vector(durations, "durations", points.shape[0] - 1)
            if np.any(seg <= 0):
                raise TrajectoryError(f"minjerk durations must be > 0 s, got {seg.tolist()}")
        self.durations = seg
        self.hold = _number(hold, "hold", nonnegative=True)
        self.starts = self.hold * np.arange(1, seg.size + 1) + np.cumsum(seg) - seg
        self.duration = float(seg.sum() + points.shape[0] * self.hold)

    def __call__(self, t: float) -> Target:
        i = int(np.searchsorted(self.starts, t, side="right")) - 1
        zero = np.zeros(self.m)
        if i < 0:
            return Target(self.waypoints[0].copy(), zero, zero.copy())
        T = self.durations[i]
        tau = (t - self.starts[i]) / T if T > 0 else 1.0
        if tau >= 1.0:
            return Target(self.waypoints[i + 1].copy(), zero, zero.copy())
        delta = self.waypoints[i + 1] - self.waypoints[i]
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2
        dds = 60 * tau * (1 - 3 * tau + 2 * tau**2)
        return Target(self.waypoints[i] + delta * s, delta * ds / T, delta * dds / T**2)


class FunctionTrajectory(TaskTrajectory):
    """A user callable ``fn(t) -> (x, xd)`` or ``(x, xd, xdd)``, each of shape (m,).

    Without xdd, the acceleration is the central difference of xd over ±1e-6 s.
    Shapes are checked on the first call.
    """

    _H = 1e-6

    def __init__(self, fn: Callable[[float], tuple], m: int) -> None:
        if not callable(fn):
            raise TrajectoryError(f"FunctionTrajectory needs a callable, got {type(fn).__name__}")
        if int(m) < 1:
            raise TrajectoryError(f"FunctionTrajectory needs m >= 1 task axes, got {m}")
        self.fn, self.m = fn, int(m)
        self._checked = False

    def _evaluate(self, t: float) -> tuple:
        out = self.fn(t)
        if not self._checked:
            if not isinstance(out, (tuple, list)) or len(out) not in (2, 3):
                raise TrajectoryError("the trajectory function must return (x, xd) or "
                                      f"(x, xd, xdd), got {type(out).__name__}")
            for name, value in zip(("x", "xd", "xdd"), out, strict=False):
                shape = np.shape(value)
                if shape != (self.m,):
                    raise TrajectoryError(f"the trajectory function returned {name} of shape "
                                          f"{shape}; it must be ({self.m},), one per task axis")
            self._checked = True
        return tuple(np.array(v, dtype=float) for v in out)

    def __call__(self, t: float) -> Target:
        out = self._evaluate(t)
        if len(out) == 3:
            return Target(*out)
        xdd = (self._evaluate(t + self._H)[1] - self._evaluate(t - self._H)[1]) / (2 * self._H)
        return Target(out[0], out[1], xdd)


class Constant(TaskTrajectory):
    """A set point: ``x`` [m] of shape (m,), zero velocity and acceleration."""

    def __init__(self, x: ArrayLike) -> None:
        self.x = _vector(x, "set point")
        self.m = self.x.size

    def __call__(self, t: float) -> Target:
        return Target(self.x.copy(), np.zeros(self.m), np.zeros(self.m))
