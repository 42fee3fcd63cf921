"""Figures of merit of closed-loop runs (the tables that show them: :mod:`ocr.experiments.report`).

The numbers come from the TRUE task error (what the arm really did: ``x_d - x`` for a position
task, the task evaluated on the plant's kinematics for orientation and pose tasks), not from
the error the controller saw through its encoders. Errors are per axis label (``x``, ``rx``)
in the axis's unit (m or rad); an orientation or pose task adds the rotation angle
``|log(R_d Rᵀ)|`` [rad] over all three axes. "Second half" means the samples with
``t >= t_end / 2``, the steady-state part once the transient from the initial pose has died out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ocr.exceptions import ResultsError
from ocr.experiments.flags import LimitExcess, limit_excess, run_flags, run_warnings
from ocr.kinematics.tasks import ROTATION_SCALE
from ocr.robots.joints import JointInfo
from ocr.sim.simulate import SimResult

__all__ = ["UNITS", "AxisError", "RunSummary", "axis_unit", "second_half", "summarize",
           "units_of"]

UNITS = {"error": "m", "torque": "N m", "time": "s", "saturation": "fraction of samples"}
"""Units of the summary's values on an arm of revolute joints (the terminal tables show errors
in mm); :func:`units_of` gives those of a given arm."""


def units_of(joints: JointInfo | None, axes: Sequence[str] | None = None,
             axis_units: Sequence[str] | None = None) -> dict[str, Any]:
    """The ``units`` of ``summary.json``: :data:`UNITS` with ``torque`` [N m, or N for a
    prismatic joint] and ``limit`` [rad or m] labelled for the arm's joints, and ``joints``,
    the position, velocity and torque units of each joint by name. With the task's axis
    labels and units (an orientation or pose task): ``error`` is ``"m or rad"``, ``axes`` maps
    each label to its unit and ``rotation_angle`` is ``"rad"``."""
    out: dict[str, Any] = dict(UNITS) if joints is None else {
        **UNITS, "torque": joints.unit("torque"), "limit": joints.unit("position"),
        "joints": joints.to_dict()}
    if axes is not None and axis_units is not None and "rad" in axis_units:
        out["error"] = "m or rad"
        out["axes"] = dict(zip(axes, axis_units, strict=True))
        out["rotation_angle"] = "rad"
    return out


def axis_unit(label: str) -> str:
    """``"rad"`` for a rotational axis label (``rx``), else ``"m"``."""
    return "rad" if label.startswith("r") else "m"


def second_half(t: np.ndarray) -> np.ndarray:
    """Boolean mask of the samples with ``t >= t_end / 2``, of shape (K,).

    Args:
        t: Sample times [s], of shape (K,); ``t_end`` is its last entry.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    return t >= t[-1] / 2.0


def _num(value: float | np.ndarray) -> float | None:
    """A plain float, or ``None`` for a value that does not exist (no samples, NaN)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _rms(a: np.ndarray, axis: int = 0) -> np.ndarray:
    if a.shape[axis] == 0:
        return np.full(a.shape[1:], np.nan)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run: inf, reported as None
        return np.sqrt(np.mean(np.square(a), axis=axis))


def _max_abs(a: np.ndarray, axis: int = 0) -> np.ndarray:
    if a.shape[axis] == 0:
        return np.full(a.shape[1:], np.nan)
    return np.max(np.abs(a), axis=axis)


def _mean(a: np.ndarray, axis: int = 0) -> np.ndarray:
    if a.shape[axis] == 0:
        return np.full(a.shape[1:], np.nan)
    return np.mean(a, axis=axis)


@dataclass(frozen=True)
class AxisError:
    """Statistics of the true error on one task axis [m, or rad for a rotational axis]; None
    where there are no samples."""

    rms: float | None
    """RMS over the run [m or rad]."""
    max: float | None
    """Largest |error| over the run [m or rad]."""
    rms_second_half: float | None
    """RMS over the second half [m or rad]."""
    max_second_half: float | None
    """Largest |error| over the second half [m or rad]."""

    @classmethod
    def of(cls, col: np.ndarray, half: np.ndarray) -> AxisError:
        """The statistics of one error column (K,) with the second-half mask."""
        return cls(_num(_rms(col)), _num(_max_abs(col)), _num(_rms(col[half])),
                   _num(_max_abs(col[half])))


@dataclass(frozen=True)
class RunSummary:
    """Figures of merit of one run. :meth:`to_dict` is its ``summary.json`` entry.

    Quantities that do not exist (no samples, zero wall time) are None. A run that did not
    complete (``status`` other than ``"completed"``) has *partial* figures: they describe the
    samples before it stopped, and no ratio is ever formed from them.
    """

    controller: str
    """Controller name."""
    status: str
    """``"completed"``, ``"interrupted"`` or ``"diverged"``."""
    message: str
    """Why the run stopped early, or empty."""
    samples: int
    """Number of samples."""
    duration: float
    """Simulated time covered [s]."""
    error: dict[str, AxisError]
    """Per task-axis label (``x``, ``rz``), statistics of the true error [m or rad]."""
    torque_rms: list[float | None]
    """RMS torque per joint [N m, or N for a prismatic joint], of length n."""
    torque_peak: list[float | None]
    """Peak |torque| per joint [N m or N], of length n."""
    saturation_fraction: list[float | None]
    """Fraction of samples in saturation, per joint."""
    saturation_any: float | None
    """Fraction of samples with any joint saturated."""
    tau_o_final: list[float | None]
    """Final optimal torque τ_o [N m or N], of length n."""
    wall_time: float
    """Wall-clock duration [s]."""
    real_time_factor: float | None
    """Simulated time / wall time (above 1 is faster than real time)."""
    ended_past_limits: list[LimitExcess] | None = None
    """The joints beyond a position limit at the last sample by more than
    :data:`~ocr.experiments.flags.LIMIT_TOLERANCE`, largest first; None: not checked (the
    summary was made without the arm's joints)."""
    max_limit_excess: LimitExcess | None = None
    """The largest excursion beyond a position limit over the run (by more than the tolerance),
    with its time; None if there was none (or it was not checked)."""
    flags: list[str] = field(default_factory=list)
    """``"past-limits"``, ``"ended-past-limits"``, ``"saturated"``
    (:func:`~ocr.experiments.flags.run_flags`)."""
    warnings: list[str] = field(default_factory=list)
    """One sentence per flag, as the terminal report prints them."""
    rotation_angle: AxisError | None = None
    """Orientation and pose tasks: statistics of the rotation angle ``|log(R_d Rᵀ)|`` [rad]
    (all three axes, whichever the task tracks); None (not in ``summary.json``) otherwise."""
    scale: float | None = None
    """Orientation and pose tasks: the length [m] weighing a radian as metres in the combined
    figures (:attr:`~ocr.kinematics.tasks.Task.weights`); None otherwise."""

    @property
    def completed(self) -> bool:
        """Whether the run covered its whole duration."""
        return self.status == "completed"

    def _weight(self, label: str) -> float:
        return 1.0 if axis_unit(label) == "m" else float(self.scale or 1.0)

    def _worst(self, field_name: str, unit: str | None = None) -> float | None:
        if unit is None:  # every axis, in metres (rotations weighed by the scale)
            values = [None if getattr(e, field_name) is None
                      else self._weight(a) * getattr(e, field_name)
                      for a, e in self.error.items()]
        else:
            values = [getattr(e, field_name) for a, e in self.error.items()
                      if axis_unit(a) == unit]
        numbers = [v for v in values if v is not None]
        return None if not numbers or len(numbers) < len(values) else max(numbers)

    @property
    def worst_rms_second_half(self) -> float | None:
        """Largest second-half RMS error over the task axes [m]; a rotational axis counts as
        ``scale`` × its error in rad (:attr:`scale`, the task's weights)."""
        return self._worst("rms_second_half")

    @property
    def worst_max_second_half(self) -> float | None:
        """Largest second-half |error| over the task axes [m], weighed as
        :attr:`worst_rms_second_half`."""
        return self._worst("max_second_half")

    def worst_of(self, unit: str, field_name: str = "rms_second_half") -> float | None:
        """The largest of one statistic over the linear (``unit="m"``) or the rotational
        (``"rad"``) axes, in that unit; None when the task has none."""
        return self._worst(field_name, unit)

    @property
    def torque_rms_max(self) -> float | None:
        """Largest RMS torque over the joints [N m]."""
        values = [v for v in self.torque_rms if v is not None]
        return max(values, default=None)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-serialisable record of ``summary.json`` (plain floats and lists); a
        position task's record has no ``rotation_angle`` nor ``scale``."""
        out = asdict(self)
        for key in ("rotation_angle", "scale"):
            if out[key] is None:
                del out[key]
        return out


def summarize(result: SimResult, axes: str | Sequence[str], joints: JointInfo | None = None,
              scale: float | None = None) -> RunSummary:
    """Figures of merit of one run.

    Args:
        result: The run.
        axes: Its task axes, one label per column of ``result.x`` (``"xz"``, or a sequence
            such as ``("x", "y", "z", "rx", "ry", "rz")``).
        joints: The arm's joints (:meth:`JointInfo.of`), for the joint-limit figures; without
            them, those are not checked (``ended_past_limits`` is None).
        scale: The task's metres per radian (orientation and pose tasks; default the run's
            ``meta["task"]["scale"]``, else :data:`~ocr.kinematics.tasks.ROTATION_SCALE`).

    Raises:
        ResultsError: ``axes`` does not match the number of task columns.
    """
    err = np.asarray(result.true_error, dtype=float)
    if err.ndim != 2 or err.shape[1] != len(axes):
        raise ResultsError(
            f"axes {axes!r} name {len(axes)} task axes but the {result.controller!r} result has "
            f"{err.shape[1] if err.ndim == 2 else '?'} task columns; pass the axes of the run")
    t = np.asarray(result.t, dtype=float)
    half = second_half(t)
    tau = np.asarray(result.tau, dtype=float)
    sat = np.asarray(result.saturated, dtype=bool)
    duration = float(t[-1] - t[0]) if t.size else 0.0
    error = {}
    for i, letter in enumerate(axes):
        error[letter] = AxisError.of(err[:, i], half)
    angle = None
    if result.angle is not None:
        angle = AxisError.of(np.asarray(result.angle, dtype=float), half)
        if scale is None:
            scale = (result.meta.get("task") or {}).get("scale", ROTATION_SCALE)
    else:
        scale = None
    tau_o_final = (np.asarray(result.tau_o, dtype=float)[-1] if len(result.tau_o)
                   else np.full(tau.shape[1], np.nan))
    wall = float(result.wall_time)
    saturation_any = (_num(_mean(np.any(sat, axis=1).astype(float))) if sat.ndim == 2
                      else None)
    ended, worst = (None, None) if joints is None else limit_excess(t, result.q, joints)
    return RunSummary(
        controller=str(result.controller), status=str(result.status),
        message=str(result.message), samples=int(t.size), duration=duration, error=error,
        torque_rms=[_num(v) for v in _rms(tau)],
        torque_peak=[_num(v) for v in _max_abs(tau)],
        saturation_fraction=[_num(v) for v in _mean(sat.astype(float))],
        saturation_any=saturation_any,
        tau_o_final=[_num(v) for v in tau_o_final], wall_time=wall,
        real_time_factor=_num(duration / wall) if wall > 0 else None,
        ended_past_limits=ended, max_limit_excess=worst,
        flags=run_flags(ended, worst, saturation_any),
        warnings=run_warnings(ended, worst, saturation_any),
        rotation_angle=angle, scale=None if scale is None else float(scale),
    )
