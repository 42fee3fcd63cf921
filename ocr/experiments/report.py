"""Plain-text tables of run summaries for the terminal: the comparison of controllers, the
per-axis and per-joint detail, and the warnings (limits, saturation) under them."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

from ocr.exceptions import ResultsError
from ocr.experiments.flags import status_text
from ocr.experiments.summary import RunSummary, axis_unit
from ocr.kinematics.tasks import ROTATION_SCALE
from ocr.robots.joints import JointInfo, unit_label
from ocr.tables import format_table

__all__ = ["comparison_table", "detail_table", "format_ratio", "warning_lines"]


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1e3 * value:.3f}"


_SHOWN = {"m": "mm", "rad": "mrad"}
"""Units of the terminal tables: errors in mm and rotations in mrad (the summary's m and rad
times 1000 alike; at the default scale of 0.1 m per rad, 1 mrad weighs as 0.1 mm)."""


def _kinds(axes) -> tuple[bool, bool]:
    """Whether the axes have linear ones and rotational ones."""
    units = [axis_unit(a) for a in axes]
    return "m" in units, "rad" in units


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


def _check(summaries: dict[str, RunSummary], axes: Sequence[str]) -> None:
    if not summaries:
        raise ResultsError("no results to compare; run at least one controller")
    for name, summary in summaries.items():
        missing = [a for a in axes if a not in summary.error]
        if missing:
            raise ResultsError(f"summary of {name!r} has no axis {missing[0]!r}; "
                               f"pass the axes of the run (it has {''.join(summary.error)!r})")


def comparison_table(summaries: dict[str, RunSummary], axes: Sequence[str],
                     margins: dict[str, float | None] | None = None,
                     joints: JointInfo | None = None) -> str:
    """A table comparing controllers, one row each, for a 100-column terminal, then the
    warnings of the runs (:func:`warning_lines`).

    Columns: status, with ``past limits`` and ``saturated`` when the run was
    (:mod:`ocr.experiments.flags`); over the second half (the steady state) the worst-axis RMS
    and max of the true error [mm]; the largest joint RMS torque [N m, N for prismatic
    joints]; the time with any joint saturated [%]; optionally the smallest joint-limit margin
    [rad or m] (``margins``, by name); and the improvement of this controller over the first
    (the first's worst-axis second-half RMS over this one's: above 1 is better), only where
    both runs completed.

    Args:
        summaries: Controller name → :func:`~ocr.experiments.summary.summarize`; the first is
            the reference.
        axes: Task axes, e.g. ``"xz"``.
        margins: Smallest joint-limit margin per controller [rad or m] (negative: past a limit).
        joints: The arm's joints, for the units (default: revolute joints).

    Raises:
        ResultsError: no summaries, or a summary lacks one of the axes.
    """
    _check(summaries, axes)
    linear, rotational = _kinds(axes)
    if rotational:
        return _pose_comparison(summaries, axes, margins, joints, linear)
    names = list(summaries)
    ref_name, ref = names[0], summaries[names[0]]
    torque = "N m" if joints is None else joints.unit("torque")
    header = ["controller", "status", "rms [mm]", "max [mm]", f"tau_rms [{torque}]", "sat [%]"]
    if margins is not None:
        header.append(f"limit margin [{'rad' if joints is None else joints.unit('position')}]")
    header.append(f"vs {ref_name}")
    rows = []
    for name in names:
        s = summaries[name]
        sat = s.saturation_any
        tau = s.torque_rms_max
        row: list[object] = [name, status_text(s.status, s.flags), _mm(s.worst_rms_second_half),
                             _mm(s.worst_max_second_half), "-" if tau is None else f"{tau:.3f}",
                             "-" if sat is None else f"{100 * sat:.1f}"]
        if margins is not None:
            margin = margins.get(name)
            row.append("-" if margin is None else f"{margin:+.3f}")
        row.append(format_ratio(ref, s, "worst_rms_second_half"))
        rows.append(row)
    note = (f"errors: second half of the run, worst task axis ({axes}); vs {ref_name}: its RMS\n"
            "over this one's (above 1 is better; only between completed runs)")
    warnings = warning_lines(summaries)
    return "\n".join([format_table(header, rows), note, *warnings])


def _pose_comparison(summaries: dict[str, RunSummary], axes,
                     margins: dict[str, float | None] | None, joints: JointInfo | None,
                     linear: bool) -> str:
    """:func:`comparison_table` of a task with rotational axes: the worst linear axis [mm], the
    worst rotational axis and the rotation angle [mrad]; vs the first on the combined figure
    (rotations weighed by the task's scale)."""
    names = list(summaries)
    ref_name, ref = names[0], summaries[names[0]]
    torque = "N m" if joints is None else joints.unit("torque")
    header = ["controller", "status"]
    if linear:
        header += ["rms [mm]", "max [mm]"]
    header += ["rot rms [mrad]", "rot max [mrad]", "angle [mrad]", f"tau_rms [{torque}]",
               "sat [%]"]
    if margins is not None:
        header.append(f"margin [{'rad' if joints is None else joints.unit('position')}]")
    header.append(f"vs {ref_name}")
    rows = []
    for name in names:
        s = summaries[name]
        row: list[object] = [name, status_text(s.status, s.flags)]
        if linear:
            row += [_mm(s.worst_of("m")), _mm(s.worst_of("m", "max_second_half"))]
        angle = s.rotation_angle
        tau, sat = s.torque_rms_max, s.saturation_any
        row += [_mm(s.worst_of("rad")), _mm(s.worst_of("rad", "max_second_half")),
                _mm(None if angle is None else angle.rms_second_half),
                "-" if tau is None else f"{tau:.3f}", "-" if sat is None else f"{100 * sat:.1f}"]
        if margins is not None:
            margin = margins.get(name)
            row.append("-" if margin is None else f"{margin:+.3f}")
        row.append(format_ratio(ref, s, "worst_rms_second_half"))
        rows.append(row)
    scale = ref.scale or ROTATION_SCALE
    kinds = "linear [mm] and rotational [mrad]" if linear else "[mrad]"
    note = (f"errors: second half of the run, worst task axis ({' '.join(axes)}), {kinds};\n"
            "angle: RMS of |log(R_d R^T)|; "
            f"vs {ref_name}: its worst axis over this one's, a rad weighed as {scale:g} m\n"
            "(above 1 is better; only between completed runs)")
    return "\n".join([format_table(header, rows), note, *warning_lines(summaries)])


def warning_lines(summaries: dict[str, RunSummary], width: int = 100) -> list[str]:
    """``"warning: pid: ended past a joint limit: ..."``, one per warning of each run, wrapped
    to ``width`` columns (continuation lines indented)."""
    return [textwrap.fill(f"warning: {name}: {text}", width, subsequent_indent="  ",
                          break_on_hyphens=False)
            for name, s in summaries.items() for text in s.warnings]


def detail_table(summaries: dict[str, RunSummary], axes: Sequence[str],
                 joints: JointInfo | None = None) -> str:
    """Per-axis and per-joint detail: RMS over the run and its second half, and the max over the
    second half of the true error on each axis [mm], one row per controller and axis; then the
    RMS and peak torque [N m, or N for a prismatic joint: a unit column says which when the
    arm has both] and time in saturation of each joint (named when ``joints`` is given).

    Raises:
        ResultsError: no summaries, or a summary lacks one of the axes.
    """
    _check(summaries, axes)
    rows = []
    rotational = _kinds(axes)[1]
    for name, s in summaries.items():
        stats = [(a, s.error[a], _SHOWN[axis_unit(a)]) for a in axes]
        if rotational and s.rotation_angle is not None:
            stats.append(("angle", s.rotation_angle, "mrad"))
        for a, e, unit in stats:
            rows.append([name, a, _mm(e.rms), _mm(e.rms_second_half), _mm(e.max_second_half),
                         _mm(e.max)] + ([unit] if rotational else []))
    if rotational:  # mm and mrad: a unit column
        axes_table = format_table(["controller", "axis", "rms", "rms 2nd half", "max 2nd half",
                                   "max", "unit"], rows)
    else:
        axes_table = format_table(["controller", "axis", "rms [mm]", "rms 2nd half [mm]",
                                   "max 2nd half [mm]", "max [mm]"], rows)
    units = None if joints is None else joints.units("torque")
    mixed = units is not None and len(set(units)) > 1
    label = "" if mixed else f" [{'N m' if units is None else unit_label(units)}]"
    table = []
    for name, s in summaries.items():
        for j, (rms, peak, sat) in enumerate(zip(s.torque_rms, s.torque_peak,
                                                 s.saturation_fraction, strict=True)):
            row = [name, j + 1 if joints is None else joints.names[j],
                   "-" if rms is None else f"{rms:.3f}", "-" if peak is None else f"{peak:.3f}",
                   "-" if sat is None else f"{100 * sat:.1f}"]
            if mixed and units is not None:
                row.insert(4, units[j])
            table.append(row)
    header = ["controller", "joint", f"tau_rms{label}", f"tau_peak{label}", "saturated [%]"]
    if mixed:
        header.insert(4, "unit")
    return f"{axes_table}\n\n{format_table(header, table)}"
