"""Figures of the paper (Figures 2-9) from closed-loop runs, as PNG files.

Each controller keeps one colour across every figure; runs are overlaid where that helps the
comparison. Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot, no global
backend switch), so importing or calling this module never touches an interactive display.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ocr.exceptions import ResultsError
from ocr.experiments.results import safe_names
from ocr.experiments.summary import axis_unit, second_half
from ocr.sim.simulate import SimResult

__all__ = ["plot_all", "plot_errors", "plot_path", "plot_torque_composition", "plot_torques"]

DPI = 120
"""Resolution of the saved figures [dots per inch]."""

_DESIRED = {"color": "black", "linestyle": "--", "linewidth": 1.2, "label": "desired"}


def _figure(rows: int, cols: int, width: float, height: float, **kwargs):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    axs = np.atleast_2d(fig.subplots(rows, cols, squeeze=False, **kwargs))
    return fig, axs


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=DPI, format="png")
    except OSError as exc:
        raise ResultsError(f"cannot save the figure {path} ({' '.join(str(exc).split())}); "
                           "check the folder and permissions") from exc
    return path


def _nonempty(results: dict[str, SimResult]) -> dict[str, SimResult]:
    kept = {name: res for name, res in results.items() if len(res.t) > 0}
    if not kept:
        raise ResultsError("nothing to plot: every result is empty (stopped before the first "
                           "sample); rerun the experiment")
    return kept


def _colours(results: dict[str, SimResult]) -> dict[str, str]:
    return {name: f"C{i % 10}" for i, name in enumerate(results)}


def _title(results: dict[str, SimResult]) -> str:
    names = " vs ".join(results)
    odd = [f"{n} {r.status}" for n, r in results.items() if r.status != "completed"]
    return names + (f"; {', '.join(odd)}" if odd else "")


def _linear(axes) -> list[int]:
    """Columns of the linear axes (all of a position task's; none of an orientation task's)."""
    return [i for i, a in enumerate(axes) if axis_unit(a) == "m"]


def _check_axes(results: dict[str, SimResult], axes) -> None:
    for name, res in results.items():
        if res.x.shape[1] != len(axes):
            raise ResultsError(f"axes {axes!r} name {len(axes)} task axes but the {name!r} run "
                               f"has {res.x.shape[1]}; pass the axes of the run")


def _reference(results: dict[str, SimResult]) -> SimResult:
    """The run with the most samples: its desired motion is drawn as the reference."""
    return max(results.values(), key=lambda r: len(r.t))


def _window(results: dict[str, SimResult]) -> float:
    """Start [s] of the common zoom window: the second half of the longest run."""
    return float(max(res.t[-1] for res in results.values())) / 2.0


def _zoom_limits(ax, arrays: Sequence[np.ndarray], axis_xy: str) -> None:
    data = np.concatenate([a for a in arrays if a.size]) if arrays else np.zeros(0)
    if data.size == 0 or not np.all(np.isfinite(data)):
        return
    lo, hi = float(np.min(data)), float(np.max(data))
    pad = 0.08 * (hi - lo) if hi > lo else max(1e-4, 0.05 * abs(hi))
    (ax.set_xlim if axis_xy == "x" else ax.set_ylim)(lo - pad, hi + pad)


def plot_path(results: dict[str, SimResult], axes: Sequence[str], path: str | os.PathLike) -> Path:
    """End-effector path against the desired one, and a zoom on the second half (Figs. 2, 5).

    The path is drawn in the plane of the first two task axes [m]; a one-axis task is drawn as
    position against time instead.

    Args:
        results: Controller name → run.
        axes: Task axes of the runs, e.g. ``"xz"``.
        path: PNG file to write.

    Returns:
        The written file.
    """
    results = _nonempty(results)
    _check_axes(results, axes)
    colours, ref, t0 = _colours(results), _reference(results), _window(results)
    fig, axs = _figure(1, 2, 11.0, 5.0)
    full, zoom = axs[0]
    cols = _linear(axes) or [0]  # an orientation task: its first axis against time
    unit = "m" if _linear(axes) else "rad"
    if len(cols) >= 2:
        (i, k), (a, b) = cols[:2], (axes[cols[0]], axes[cols[1]])
        for ax, title in ((full, "whole run"), (zoom, f"zoom: t >= {t0:.3g} s (steady state)")):
            xs, ys = [], []
            mask = ref.t >= t0 if ax is zoom else slice(None)
            ax.plot(ref.x_d[mask, i], ref.x_d[mask, k], **_DESIRED)
            xs.append(ref.x_d[mask, i])
            ys.append(ref.x_d[mask, k])
            for name, res in results.items():
                m = res.t >= t0 if ax is zoom else slice(None)
                ax.plot(res.x[m, i], res.x[m, k], color=colours[name], linewidth=1.3, label=name)
                xs.append(res.x[m, i])
                ys.append(res.x[m, k])
                if ax is full:
                    ax.plot(res.x[0, i], res.x[0, k], "o", color=colours[name], markersize=5)
            ax.set_xlabel(f"{a} [m]")
            ax.set_ylabel(f"{b} [m]")
            ax.set_title(title)
            ax.grid(True, alpha=0.3)
            if ax is full:
                ax.set_aspect("equal", adjustable="datalim")
            else:
                _zoom_limits(ax, xs, "x")
                _zoom_limits(ax, ys, "y")
        full.legend(loc="best", fontsize=9)
        fig.suptitle(f"End-effector path in the {a}-{b} plane ({_title(results)}); "
                     "dots: start")
    else:
        i = cols[0]
        a = axes[i]
        for ax, title in ((full, "whole run"), (zoom, f"zoom: t >= {t0:.3g} s (steady state)")):
            mask = ref.t >= t0 if ax is zoom else slice(None)
            ax.plot(ref.t[mask], ref.x_d[mask, i], **_DESIRED)
            for name, res in results.items():
                m = res.t >= t0 if ax is zoom else slice(None)
                ax.plot(res.t[m], res.x[m, i], color=colours[name], linewidth=1.3, label=name)
            ax.set_xlabel("time [s]")
            ax.set_ylabel(f"{a} [{unit}]" if unit == "m" else f"{a}: turn from the start [rad]")
            ax.set_title(title)
            ax.grid(True, alpha=0.3)
        full.legend(loc="best", fontsize=9)
        what = "position along" if unit == "m" else "orientation about"
        fig.suptitle(f"End-effector {what} {a} ({_title(results)})")
    return _save(fig, path)


def plot_errors(results: dict[str, SimResult], axes: Sequence[str], path: str | os.PathLike
                ) -> Path:
    """True task errors per axis against time, with a zoom (Figs. 3, 6): ``x_d - x`` [mm] on
    linear axes; on rotational axes ``log(R_d Rᵀ)`` [mrad], then the rotation angle
    ``|log(R_d Rᵀ)|`` [mrad] (orientation and pose tasks).

    Args:
        results: Controller name → run.
        axes: Task axes of the runs, e.g. ``"xz"``.
        path: PNG file to write.

    Returns:
        The written file.
    """
    results = _nonempty(results)
    _check_axes(results, axes)
    colours, t0 = _colours(results), _window(results)
    angle = all(res.angle is not None for res in results.values())
    panels = len(axes) + int(angle)
    fig, axs = _figure(panels, 2, 11.0, 2.6 * panels + 0.8, sharex="col")
    for i in range(panels):
        a = axes[i] if i < len(axes) else "angle"
        for j, ax in enumerate(axs[i]):
            for name, res in results.items():
                m = res.t >= t0 if j else slice(None)
                series = (res.true_error[m, i] if a != "angle" or res.angle is None
                          else res.angle[m])
                ax.plot(res.t[m], 1e3 * series, color=colours[name], linewidth=1.1, label=name)
            ax.axhline(0.0, color="black", linewidth=0.6)
            if a == "angle":
                ax.set_ylabel("|log(R_d Rᵀ)| [mrad]")
            elif axis_unit(a) == "rad":
                ax.set_ylabel(f"e_{a} (log R_d Rᵀ) [mrad]")
            else:
                ax.set_ylabel(f"e_{a} = {a}_d - {a} [mm]")
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title("whole run" if j == 0 else f"zoom: t >= {t0:.3g} s (steady state)")
            if i == panels - 1:
                ax.set_xlabel("time [s]")
    axs[0, 0].legend(loc="best", fontsize=9)
    kind = "Cartesian" if not any(axis_unit(a) == "rad" for a in axes) else "Pose"
    fig.suptitle(f"{kind} tracking errors ({_title(results)})")
    return _save(fig, path)


def _bounds(bound: float | Sequence[float] | np.ndarray | None, n: int) -> np.ndarray | None:
    if bound is None:
        return None
    b = np.broadcast_to(np.asarray(bound, dtype=float), (n,)) if np.ndim(bound) == 0 else \
        np.asarray(bound, dtype=float)
    if b.shape != (n,):
        raise ResultsError(f"torque bound {bound!r} must be one value or {n} values")
    return b


def plot_torques(results: dict[str, SimResult], joint_names: Sequence[str],
                 path: str | os.PathLike,
                 bound: float | Sequence[float] | np.ndarray | None = None,
                 torque_units: Sequence[str] | None = None) -> Path:
    """Applied joint torques against time, one panel per joint (Figs. 4, 7).

    Args:
        results: Controller name → run.
        joint_names: Names of the n joints.
        path: PNG file to write.
        bound: Torque bound [N m, or N] drawn as ±lines: one value or one per joint.
        torque_units: Unit per joint (``"N m"``, ``"N"`` for a prismatic joint; default N m).

    Returns:
        The written file.
    """
    results = _nonempty(results)
    n = len(joint_names)
    for name, res in results.items():
        if res.tau.shape[1] != n:
            raise ResultsError(f"the {name!r} run has {res.tau.shape[1]} joints but {n} joint "
                               "names were given; pass the robot's joint names")
    b = _bounds(bound, n)
    colours = _colours(results)
    fig, axs = _figure(n, 1, 10.0, 2.3 * n + 0.8, sharex="col")
    for i, joint in enumerate(joint_names):
        ax = axs[i, 0]
        for name, res in results.items():
            ax.plot(res.t, res.tau[:, i], color=colours[name], linewidth=1.1, label=name)
        if b is not None:
            for sign in (1.0, -1.0):
                ax.axhline(sign * b[i], color="red", linestyle=":", linewidth=1.2,
                           label=f"bound ±{b[i]:g} {_unit(torque_units, i)}" if sign > 0
                           else None)
        ax.set_ylabel(f"τ {joint} [{_unit(torque_units, i)}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"Joint input torques ({_title(results)})")
    return _save(fig, path)


def _unit(units: Sequence[str] | None, i: int) -> str:
    return "N m" if units is None else units[i]


def plot_torque_composition(result: SimResult, joint_names: Sequence[str],
                            path: str | os.PathLike,
                            torque_units: Sequence[str] | None = None) -> Path:
    """Per joint, the feedback ``J^T F_PID``, the optimal part τ_o and the applied τ (Figs. 8, 9).

    Args:
        result: One run (typically PID + on-line optimal control).
        joint_names: Names of the n joints.
        path: PNG file to write.
        torque_units: Unit per joint (``"N m"``, ``"N"`` for a prismatic joint; default N m).

    Returns:
        The written file.
    """
    if len(result.t) == 0:
        raise ResultsError(f"nothing to plot: the {result.controller!r} run is empty; rerun it")
    n = len(joint_names)
    if result.tau.shape[1] != n:
        raise ResultsError(f"the {result.controller!r} run has {result.tau.shape[1]} joints but "
                           f"{n} joint names were given; pass the robot's joint names")
    fig, axs = _figure(n, 2, 12.0, 2.4 * n + 0.9, sharex="col")
    t = result.t
    for i, joint in enumerate(joint_names):
        for j, ax in enumerate(axs[i]):
            m = second_half(t) if j else slice(None)
            ax.plot(t[m], result.tau_task[m, i], color="C2", linewidth=1.1,
                    label="feedback Jᵀ F_PID")
            ax.plot(t[m], result.tau_o[m, i], color="C3", linewidth=1.4, label="optimal τ_o")
            ax.plot(t[m], result.tau[m, i], color="black", linewidth=0.9, linestyle="--",
                    label="applied τ")
            ax.axhline(0.0, color="grey", linewidth=0.5)
            ax.set_ylabel(f"τ {joint} [{_unit(torque_units, i)}]")
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title("whole run" if j == 0 else "zoom: second half (steady state)")
    axs[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    status = "" if result.status == "completed" else f", {result.status}"
    fig.suptitle(f"Joint torque composition of {result.controller}{status}")
    return _save(fig, path)


def plot_all(results: dict[str, SimResult], axes: Sequence[str], joint_names: Sequence[str],
             out_dir: str | os.PathLike,
             bound: float | Sequence[float] | np.ndarray | None = None,
             torque_units: Sequence[str] | None = None) -> list[Path]:
    """Every figure into ``out_dir``: ``path.png``, ``errors.png``, ``torques.png`` and
    ``composition_<controller>.png`` for each run whose τ_o is not identically zero; torques in
    ``torque_units`` per joint (default N m).

    ``<controller>`` is the safe file stem of :func:`ocr.experiments.results.safe_names`
    (``pid+oc`` → ``pid_oc``).

    Returns:
        The written files.
    """
    out = Path(out_dir)
    written = [plot_path(results, axes, out / "path.png"),
               plot_errors(results, axes, out / "errors.png"),
               plot_torques(results, joint_names, out / "torques.png", bound=bound,
                            torque_units=torque_units)]
    stems = safe_names(list(results))
    for name, res in results.items():
        if len(res.t) and np.any(np.asarray(res.tau_o) != 0):
            written.append(plot_torque_composition(res, joint_names,
                                                   out / f"composition_{stems[name]}.png",
                                                   torque_units))
    return written
