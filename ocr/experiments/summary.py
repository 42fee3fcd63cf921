"""Figures of merit of closed-loop runs, and a plain-text table comparing controllers.

The numbers come from the TRUE Cartesian error ``x_d - x`` (what the arm really did), not from
the error the controller saw through its encoders. "Second half" means the samples with
``t >= t_end / 2``, the steady-state part once the transient from the initial pose has died out.
"""

from __future__ import annotations

import math

import numpy as np

from ocr.exceptions import ResultsError
from ocr.sim.simulate import SimResult
from ocr.tables import format_table

__all__ = ["comparison_table", "second_half", "summarize"]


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
    return np.sqrt(np.mean(np.square(a), axis=axis))


def _max_abs(a: np.ndarray, axis: int = 0) -> np.ndarray:
    if a.shape[axis] == 0:
        return np.full(a.shape[1:], np.nan)
    return np.max(np.abs(a), axis=axis)


def _mean(a: np.ndarray, axis: int = 0) -> np.ndarray:
    if a.shape[axis] == 0:
        return np.full(a.shape[1:], np.nan)
    return np.mean(a, axis=axis)


def summarize(result: SimResult, axes: str) -> dict:
    """Figures of merit of one run, as a JSON-serialisable dict of plain floats and lists.

    Args:
        result: The run.
        axes: Its task axes, one letter per column of ``result.x`` (e.g. ``"xz"``).

    Returns:
        A dict with ``controller``, ``status``, ``message``, ``samples``, ``duration`` [s],
        ``error`` (per axis letter: ``rms``, ``max``, ``rms_second_half``, ``max_second_half``
        of the true error [m]), per joint lists ``torque_rms`` and ``torque_peak`` [N m] and
        ``saturation_fraction`` (fraction of samples in saturation), ``saturation_any`` (fraction
        with any joint saturated), ``tau_o_final`` [N m], ``wall_time`` [s] and
        ``real_time_factor`` (simulated time / wall time, above 1 is faster than real time).
        Quantities that do not exist (no samples, zero wall time) are ``None``.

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
        error[letter] = {
            "rms": _num(_rms(col)),
            "max": _num(_max_abs(col)),
            "rms_second_half": _num(_rms(col[half])),
            "max_second_half": _num(_max_abs(col[half])),
        }
    tau_o_final = (np.asarray(result.tau_o, dtype=float)[-1] if len(result.tau_o)
                   else np.full(tau.shape[1], np.nan))
    wall = float(result.wall_time)
    return {
        "controller": str(result.controller),
        "status": str(result.status),
        "message": str(result.message),
        "samples": int(t.size),
        "duration": duration,
        "error": error,
        "torque_rms": [_num(v) for v in _rms(tau)],
        "torque_peak": [_num(v) for v in _max_abs(tau)],
        "saturation_fraction": [_num(v) for v in _mean(sat.astype(float))],
        "saturation_any": _num(_mean(np.any(sat, axis=1).astype(float))) if sat.ndim == 2
        else None,
        "tau_o_final": [_num(v) for v in tau_o_final],
        "wall_time": wall,
        "real_time_factor": _num(duration / wall) if wall > 0 else None,
    }


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1e3 * value:.3f}"


def _ratio(reference: float | None, value: float | None) -> str:
    if reference is None or value is None or value == 0:
        return "-"
    return f"{reference / value:.2f}"


def comparison_table(summaries: dict[str, dict], axes: str) -> str:
    """A plain-text table comparing controllers, one row each.

    Columns: status; per axis the RMS of the true error over the whole run and its second half
    and the max |error| [mm]; the RMS torque of each joint [N m]; the time in saturation (any
    joint) [%]; then per axis the improvement ratio of the first controller over this one on the
    RMS error (whole run and second half, e.g. ``pid/pid+oc rms_x``: above 1 means this
    controller tracks better than the first).

    Args:
        summaries: Controller name → :func:`summarize` output; the first is the reference.
        axes: Task axes, e.g. ``"xz"``.

    Raises:
        ResultsError: no summaries, or a summary lacks one of the axes.
    """
    if not summaries:
        raise ResultsError("no results to compare; run at least one controller")
    for name, summary in summaries.items():
        missing = [a for a in axes if a not in summary.get("error", {})]
        if missing:
            raise ResultsError(f"summary of {name!r} has no axis {missing[0]!r}; "
                               f"pass the axes of the run (it has {''.join(summary['error'])!r})")
    names = list(summaries)
    ref_name, ref = names[0], summaries[names[0]]
    header = ["controller", "status"]
    for a in axes:
        header += [f"rms_{a} [mm]", f"rms_{a} 2nd half [mm]", f"max_{a} [mm]"]
    header += ["tau_rms [N m]", "saturated [%]"]
    ratio_header = []
    for a in axes:
        ratio_header += [f"{ref_name}/this rms_{a}", f"{ref_name}/this rms_{a} 2nd half"]
    rows = []
    for name in names:
        s = summaries[name]
        row: list[object] = [name, s.get("status", "?")]
        for a in axes:
            e = s["error"][a]
            row += [_mm(e["rms"]), _mm(e["rms_second_half"]), _mm(e["max"])]
        row.append(" ".join("-" if v is None else f"{v:.3f}" for v in s.get("torque_rms", [])))
        sat = s.get("saturation_any")
        row.append("-" if sat is None else f"{100 * sat:.1f}")
        for a in axes:
            e, r = s["error"][a], ref["error"][a]
            row += [_ratio(r["rms"], e["rms"]), _ratio(r["rms_second_half"], e["rms_second_half"])]
        rows.append(row)
    main = format_table(header, [r[:len(header)] for r in rows])
    ratios = format_table(["controller"] + ratio_header,
                           [[r[0]] + r[len(header):] for r in rows])
    return (f"{main}\n\nImprovement over {ref_name} (ratio of RMS true errors, above 1 is "
            f"better):\n{ratios}")
