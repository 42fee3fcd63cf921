"""Figures and Markdown tables of the bundled studies, from their ``results.csv``.

Usage (after ``ocr sweep NAME``, results in ``results/studies/NAME``; figures go to
``docs/images/studies/KIND.png``)::

    python scripts/plot_study.py gamma-sweep results/studies/gamma-sweep
    python scripts/plot_study.py mass-mismatch results/studies/mass-mismatch
    python scripts/plot_study.py table results/studies/paper-vs-redundant --group arm,controller \
        --columns rms_x_2nd_half,rms_z_2nd_half,null_self_motion

``table`` prints a Markdown table: one line per group, each column (``name`` or
``name:stat``, stat one of mean, median, min, max) over the group's completed runs, errors in
mm.
"""

from __future__ import annotations

import argparse
import statistics
from collections import defaultdict
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ocr.studies.runner import read_results

__all__ = ["gamma_sweep_figure", "main", "markdown_table", "mass_mismatch_figure"]

_MM = ("rms", "max", "rms_error")


def _value(row: dict[str, str], column: str) -> float:
    return float(row[column]) if row.get(column) else float("nan")


def gamma_sweep_figure(rows: list[dict[str, str]]) -> Figure:
    """Second-half RMS error against the γ scale, clamped and unclamped τ_o, diverged marked."""
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    reference = [r for r in rows if float(r["optimal.gamma_scale"]) == 0]
    if reference:
        ax.axhline(1e3 * _value(reference[0], "rms_error_2nd_half"), color="0.4", ls="--",
                   label="γ scale 0 (= PID)")
    ax.axvline(1000, color="0.7", ls=":", label="1000: per-sample reading at 1 kHz")
    done = [1e3 * _value(r, "rms_error_2nd_half") for r in rows if r["status"] == "completed"]
    top = 1.3 * max(done, default=1.0)  # where the diverged runs are drawn
    for clamp, color, label in (("true", "C0", "τ_o clamped"), ("false", "C3", "τ_o free")):
        sel = sorted((r for r in rows if r["optimal.clamp_tau_o"] == clamp
                      and float(r["optimal.gamma_scale"]) > 0),
                     key=lambda r: float(r["optimal.gamma_scale"]))
        scale = np.array([float(r["optimal.gamma_scale"]) for r in sel])
        err = np.array([1e3 * _value(r, "rms_error_2nd_half") for r in sel])
        ok = np.array([r["status"] == "completed" for r in sel])
        ax.plot(scale[ok], err[ok], "o-", color=color, label=label)
        if (~ok).any():
            ax.plot(scale[~ok], np.full((~ok).sum(), top), "x", color=color, ms=10, mew=2,
                    label=f"{label}: diverged (drawn at the top)")
    ax.set(xscale="log", yscale="log", xlabel="γ scale (× Table 4's γ read as a flow gain)",
           ylabel="RMS |x_d − x|, second half [mm]",
           title="Paper arm, PID + on-line optimal control: step size γ")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def mass_mismatch_figure(rows: list[dict[str, str]]) -> Figure:
    """Distribution of the second-half RMS error per controller, one panel per arm."""
    arms = list(dict.fromkeys(r["arm"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    fig = Figure(figsize=(5.0 * len(arms), 4.5), layout="constrained")
    rng = np.random.default_rng(0)
    for i, arm in enumerate(arms):
        ax = fig.add_subplot(1, len(arms), i + 1)
        data, diverged = [], []
        for name in controllers:
            sel = [r for r in rows if r["arm"] == arm and r["controller"] == name]
            data.append([1e3 * _value(r, "rms_error_2nd_half") for r in sel
                         if r["status"] == "completed"])
            diverged.append(sum(r["status"] != "completed" for r in sel))
        ax.boxplot(data, tick_labels=controllers, showfliers=False)
        for k, values in enumerate(data):
            ax.plot(k + 1 + rng.uniform(-0.12, 0.12, len(values)), values, ".", color="C0",
                    alpha=0.6)
            if diverged[k]:
                ax.annotate(f"{diverged[k]} diverged", (k + 1, 1), xycoords=("data", "axes "
                            "fraction"), ha="center", va="top", color="C3", fontsize=8)
        ax.set(yscale="log", title=f"{arm}: ±20 % body masses, {len(data[0])} plants",
               ylabel="RMS |x_d − x|, second half [mm]" if i == 0 else None)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    return fig


def markdown_table(rows: list[dict[str, str]], group: list[str], columns: list[str]) -> str:
    """Markdown: one line per group; each column (``name`` or ``name:stat``, stat one of mean,
    median, min, max; default mean) over the group's completed runs, errors in mm."""
    groups: dict[tuple, list[dict[str, str]]] = defaultdict(list)
    for row in sorted(rows, key=lambda r: int(r["index"])):  # in run order
        groups[tuple(row[g] for g in group)].append(row)
    head = [*group, "runs", "status", *(f"{c} [mm]" if c.startswith(_MM) else c
                                         for c in columns)]
    stats = {"mean": statistics.fmean, "median": statistics.median, "min": min, "max": max}
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, sel in groups.items():
        done = [r for r in sel if r["status"] == "completed"]
        statuses = ", ".join(sorted({r["status"] for r in sel}))
        cells = []
        for spec in columns:
            c, _, stat = spec.partition(":")
            values = [_value(r, c) for r in done if r.get(c)]
            if not values:
                cells.append("-")
                continue
            value = stats[stat or "mean"](values)
            cells.append(f"{1e3 * value:.3f}" if c.startswith(_MM) else f"{value:.4g}")
        lines.append("| " + " | ".join([*key, str(len(sel)), statuses, *cells]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=("gamma-sweep", "mass-mismatch", "table"))
    parser.add_argument("results", help="study results folder (or its results.csv)")
    parser.add_argument("--out", default="docs/images/studies", help="figure folder")
    parser.add_argument("--group", default="controller", help="table: grouping columns")
    parser.add_argument("--columns", default="rms_error,rms_error_2nd_half",
                        help="table: columns to average")
    args = parser.parse_args(argv)
    rows = read_results(args.results)
    if args.kind == "table":
        print(markdown_table(rows, args.group.split(","), args.columns.split(",")))
        return
    fig = gamma_sweep_figure(rows) if args.kind == "gamma-sweep" else mass_mismatch_figure(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{args.kind}.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
