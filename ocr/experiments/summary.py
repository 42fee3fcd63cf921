"""Figures of merit of closed-loop runs, and a plain-text table comparing controllers.

The numbers come from the TRUE Cartesian error ``x_d - x`` (what the arm really did), not from
the error the controller saw through its encoders. "Second half" means the samples with
``t >= t_end / 2``, the steady-state part once the transient from the initial pose has died out.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ocr.exceptions import ResultsError
from ocr.sim.simulate import SimResult
from ocr.tables import format_table

__all__ = ["UNITS", "AxisError", "RunSummary", "comparison_table", "detail_table", "format_ratio",
           "second_half", "summarize"]

UNITS = {"error": "m", "torque": "N m", "time": "s", "saturation": "fraction of samples"}
"""Units of the summary's values (the terminal tables show errors in mm)."""


def second_half(t: np.ndarray) -> np.ndarray:
    """Boolean mask of the samples with ``t >= t_end / 2``, of shape (K,).

    Args:
        t: Sample times [s], of shape (K,); ``t_end`` is its last entry.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    return t >= t[-1] / 2.0


def _num(value: float) -> float | None:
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
    """Statistics of the true error on one task axis [m]; None where there are no samples."""

    rms: float | None
    """RMS over the run [m]."""
    max: float | None
    """Largest |error| over the run [m]."""
    rms_second_half: float | None
    """RMS over the second half [m]."""
    max_second_half: float | None
    """Largest |error| over the second half [m]."""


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
    """Per task-axis letter, statistics of the true error [m]."""
    torque_rms: list[float | None]
    """RMS torque per joint [N m], of length n."""
    torque_peak: list[float | None]
    """Peak |torque| per joint [N m], of length n."""
    saturation_fraction: list[float | None]
    """Fraction of samples in saturation, per joint."""
    saturation_any: float | None
    """Fraction of samples with any joint saturated."""
    tau_o_final: list[float | None]
    """Final optimal torque τ_o [N m], of length n."""
    wall_time: float
    """Wall-clock duration [s]."""
    real_time_factor: float | None
    """Simulated time / wall time (above 1 is faster than real time)."""

    @property
    def completed(self) -> bool:
        """Whether the run covered its whole duration."""
        return self.status == "completed"

    @property
    def worst_rms_second_half(self) -> float | None:
        """Largest second-half RMS error over the task axes [m]."""
        values = [e.rms_second_half for e in self.error.values()]
        return None if not values or None in values else max(values)

    @property
    def worst_max_second_half(self) -> float | None:
        """Largest second-half |error| over the task axes [m]."""
        values = [e.max_second_half for e in self.error.values()]
        return None if not values or None in values else max(values)

    @property
    def torque_rms_max(self) -> float | None:
        """Largest RMS torque over the joints [N m]."""
        values = [v for v in self.torque_rms if v is not None]
        return max(values, default=None)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-serialisable record of ``summary.json`` (plain floats and lists)."""
        return asdict(self)


def summarize(result: SimResult, axes: str) -> RunSummary:
    """Figures of merit of one run.

    Args:
        result: The run.
        axes: Its task axes, one letter per column of ``result.x`` (e.g. ``"xz"``).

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
        col = err[:, i]
        error[letter] = AxisError(_num(_rms(col)), _num(_max_abs(col)), _num(_rms(col[half])),
                                  _num(_max_abs(col[half])))
    tau_o_final = (np.asarray(result.tau_o, dtype=float)[-1] if len(result.tau_o)
                   else np.full(tau.shape[1], np.nan))
    wall = float(result.wall_time)
    return RunSummary(
        controller=str(result.controller), status=str(result.status),
        message=str(result.message), samples=int(t.size), duration=duration, error=error,
        torque_rms=[_num(v) for v in _rms(tau)],
        torque_peak=[_num(v) for v in _max_abs(tau)],
        saturation_fraction=[_num(v) for v in _mean(sat.astype(float))],
        saturation_any=_num(_mean(np.any(sat, axis=1).astype(float))) if sat.ndim == 2
        else None,
        tau_o_final=[_num(v) for v in tau_o_final], wall_time=wall,
        real_time_factor=_num(duration / wall) if wall > 0 else None,
    )


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1e3 * value:.3f}"


def format_ratio(reference: RunSummary, run: RunSummary, value: str) -> str:
    """``reference / run`` of a figure (a :class:`RunSummary` attribute, e.g.
    ``"worst_rms_second_half"``), as ``"12.3x"``: only where both runs completed (a diverged
    run's early samples are no score), ``"-"`` otherwise; large ratios in powers of ten."""
    a, b = getattr(reference, value), getattr(run, value)
    if not (reference.completed and run.completed) or a is None or b is None or b == 0:
        return "-"
    ratio = a / b
    return f"{ratio:.2f}x" if ratio < 100 else (f"{ratio:.0f}x" if ratio < 1e4
                                                 else f"{ratio:.1e}x")


def _check(summaries: dict[str, RunSummary], axes: str) -> None:
    if not summaries:
        raise ResultsError("no results to compare; run at least one controller")
    for name, summary in summaries.items():
        missing = [a for a in axes if a not in summary.error]
        if missing:
            raise ResultsError(f"summary of {name!r} has no axis {missing[0]!r}; "
                               f"pass the axes of the run (it has {''.join(summary.error)!r})")


def comparison_table(summaries: dict[str, RunSummary], axes: str,
                     margins: dict[str, float | None] | None = None) -> str:
    """A table comparing controllers, one row each, for a 100-column terminal.

    Columns: status; over the second half (the steady state) the worst-axis RMS and max of the
    true error [mm]; the largest joint RMS torque [N m]; the time with any joint saturated
    [%]; optionally the smallest joint-limit margin [rad] (``margins``, by name); and the
    improvement of this controller over the first (the first's worst-axis second-half RMS over
    this one's: above 1 is better), only where both runs completed.

    Args:
        summaries: Controller name → :func:`summarize`; the first is the reference.
        axes: Task axes, e.g. ``"xz"``.
        margins: Smallest joint-limit margin per controller [rad] (negative: past a limit).

    Raises:
        ResultsError: no summaries, or a summary lacks one of the axes.
    """
    _check(summaries, axes)
    names = list(summaries)
    ref_name, ref = names[0], summaries[names[0]]
    header = ["controller", "status", "rms [mm]", "max [mm]", "tau_rms [N m]", "sat [%]"]
    if margins is not None:
        header.append("limit margin [rad]")
    header.append(f"vs {ref_name}")
    rows = []
    for name in names:
        s = summaries[name]
        sat = s.saturation_any
        tau = s.torque_rms_max
        row: list[object] = [name, s.status, _mm(s.worst_rms_second_half),
                             _mm(s.worst_max_second_half), "-" if tau is None else f"{tau:.3f}",
                             "-" if sat is None else f"{100 * sat:.1f}"]
        if margins is not None:
            margin = margins.get(name)
            row.append("-" if margin is None else f"{margin:+.3f}")
        row.append(format_ratio(ref, s, "worst_rms_second_half"))
        rows.append(row)
    note = (f"errors: second half of the run, worst task axis ({axes}); vs {ref_name}: its RMS\n"
            "over this one's (above 1 is better; only between completed runs)")
    return f"{format_table(header, rows)}\n{note}"


def detail_table(summaries: dict[str, RunSummary], axes: str) -> str:
    """Per-axis and per-joint detail: RMS over the run and its second half, and the max over the
    second half of the true error on each axis [mm], one row per controller and axis; then the
    RMS and peak torque [N m] and time in saturation of each joint.

    Raises:
        ResultsError: no summaries, or a summary lacks one of the axes.
    """
    _check(summaries, axes)
    rows = []
    for name, s in summaries.items():
        for a in axes:
            e = s.error[a]
            rows.append([name, a, _mm(e.rms), _mm(e.rms_second_half), _mm(e.max_second_half),
                         _mm(e.max)])
    axes_table = format_table(["controller", "axis", "rms [mm]", "rms 2nd half [mm]",
                               "max 2nd half [mm]", "max [mm]"], rows)
    joints = []
    for name, s in summaries.items():
        for j, (rms, peak, sat) in enumerate(zip(s.torque_rms, s.torque_peak,
                                                 s.saturation_fraction, strict=True)):
            joints.append([name, j + 1, "-" if rms is None else f"{rms:.3f}",
                           "-" if peak is None else f"{peak:.3f}",
                           "-" if sat is None else f"{100 * sat:.1f}"])
    joints_table = format_table(["controller", "joint", "tau_rms [N m]", "tau_peak [N m]",
                                 "saturated [%]"], joints)
    return f"{axes_table}\n\n{joints_table}"
