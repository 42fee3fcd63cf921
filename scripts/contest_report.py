"""Tables and figure of docs/comparison.md from the contest's CSVs (scripts/contest.py).

Every number in the document comes from ``results/contest``: ``python scripts/contest_report.py
[--out results/contest]`` rewrites the generated block and the figure after the studies.
``--task pose --out results/pose-contest`` (with the contest's ``--scales``) rewrites the pose
contest's blocks instead (``<!-- posecontest:NAME -->``; no figure).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from contest import (
    ARMS,
    REPO,
    SCALES,
    TASK,
    _rows,
    add_task_options,
    cell,
    configure_from,
    contestants,
    tuned_rows,
)

KINDS = {"nominal": ("nominal",), "realistic": ("realistic-1", "realistic-2"),
         "mujoco": ("mujoco",)}


def _mm(value: float | None) -> str:
    return "-" if value is None else (f"{1e3 * value:.3g}" if value < 1 else "≥1000")


def collect(out: Path) -> dict:
    """(arm, label, column, kind) → :func:`contest.cell` of the rows."""
    people = contestants()
    names = {t["name"]: label for label, t in people.items()}
    table: dict = {}
    defaults = _rows(out / "defaults" / "results.csv")
    choice = json.loads((out / "choice.json").read_text()) if (out / "choice.json").is_file() \
        else {}
    for column, rows_of in (("defaults", lambda arm: defaults),
                            ("tuned", lambda arm: tuned_rows(out, arm, choice))):
        for arm in ARMS:
            rows = [r for r in rows_of(arm) if r["case"].startswith(f"{arm}/")]
            for name, label in names.items():
                mine = [r for r in rows if r["controller"] == name]
                for kind, plants in KINDS.items():
                    table[(arm, label, column, kind)] = cell(
                        [r for r in mine if r["plant_kind"] in plants])
    return table


def markdown(out: Path) -> str:
    """The generated block: per arm, one row per controller."""
    table = collect(out)
    choice = json.loads((out / "choice.json").read_text()) if (out / "choice.json").is_file() \
        else {}
    lines = []
    for arm in ARMS:
        if not any(table[(arm, label, "defaults", "nominal")]["runs"]
                   for label in contestants()):
            continue
        lines += [f"### {arm}", "",
                  "| controller | defaults: nominal | realistic | mujoco | tuned (scale): "
                  "nominal | realistic | mujoco | τ RMS [N m] | sat [%] | limit margin [rad] |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for label in contestants():
            d = {k: table[(arm, label, "defaults", k)] for k in KINDS}
            t = {k: table[(arm, label, "tuned", k)] for k in KINDS}
            pick = choice.get(arm, {}).get(label, {})
            scale = pick.get("scale", 1.0)
            note = "" if pick.get("feasible", True) else " (none feasible)"
            div = sum(c["diverged"] for c in (*d.values(), *t.values()))
            margin = min((c["margin"] for c in (*d.values(), *t.values())
                          if c["margin"] is not None), default=None)
            sat = d["nominal"]["sat"]
            tau = d["nominal"]["tau"]
            lines.append(
                f"| {label} | {_mm(d['nominal']['rms'])} | {_mm(d['realistic']['rms'])} | "
                f"{_mm(d['mujoco']['rms'])} | ×{scale:g}{note}: {_mm(t['nominal']['rms'])} | "
                f"{_mm(t['realistic']['rms'])} | {_mm(t['mujoco']['rms'])} | "
                f"{'-' if tau is None else f'{tau:.3g}'} | "
                f"{'-' if sat is None else f'{100 * sat:.1f}'} | "
                f"{'-' if margin is None else f'{margin:+.2f}'}"
                f"{f' ({div} diverged)' if div else ''} |")
        lines.append("")
    return "\n".join(lines)


def targets(out: Path, label: str = "pid+g+oc") -> str:
    """The issue's targets for one contestant, per arm: its worst-axis RMS against pid's and
    pid+g's (defaults; nominal and realistic plants), divergences and the smallest limit
    margin over all its runs (defaults and tuned, every plant)."""
    table = collect(out)
    lines = [f"| arm | pid / {label}: nominal | realistic | below pid+g: nominal | realistic | "
             "diverged | limit margin [rad] |", "|---|---|---|---|---|---|---|"]
    for arm in ARMS:
        mine = {k: table[(arm, label, "defaults", k)] for k in KINDS}
        if not mine["nominal"]["runs"]:
            continue
        cells = []
        for ref in ("pid", "pid+g"):
            for kind in ("nominal", "realistic"):
                a, b = table[(arm, ref, "defaults", kind)]["rms"], mine[kind]["rms"]
                if a is None or b is None:
                    cells.append("-")
                elif ref == "pid":
                    cells.append(f"{a / b:.0f}×" + ("" if a / b >= 10 else " ✗"))
                else:
                    cells.append("yes" if b < a else f"no ({_mm(b)} vs {_mm(a)} mm) ✗")
        every = [table[(arm, label, col, k)] for col in ("defaults", "tuned") for k in KINDS]
        diverged = sum(c["diverged"] for c in every)
        margin = min((c["margin"] for c in every if c["margin"] is not None), default=None)
        lines.append(f"| {arm} | {' | '.join(cells)} | {diverged or 'none'} | "
                     f"{'-' if margin is None else f'{margin:+.2f}'}"
                     f"{' ✗' if margin is not None and margin < 0 else ''} |")
    return "\n".join(lines)


def figure(out: Path, path: Path) -> None:
    """Error vs torque effort per arm (defaults, nominal), one marker per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = collect(out)
    arms = [a for a in ARMS if any(table[(a, lab, "defaults", "nominal")]["runs"]
                                   for lab in contestants())]
    cols = 4
    rows = (len(arms) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    markers = "os^vDP*Xh"
    for ax, arm in zip(axes.flat, arms, strict=False):
        for i, label in enumerate(contestants()):
            c = table[(arm, label, "defaults", "nominal")]
            if c["rms"] is not None and c["tau"] is not None:
                ax.scatter(c["tau"], 1e3 * c["rms"], marker=markers[i % len(markers)],
                           label=label)
        ax.set_yscale("log")
        ax.set_title(arm, fontsize=9)
        ax.set_xlabel("max joint RMS torque [N m]", fontsize=7)
        ax.set_ylabel("worst-axis RMS [mm]", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(arms):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pair(c: dict) -> str:
    """A pose cell: worst linear axis [mm] / worst rotational axis [mrad], and its flags."""
    if c["runs"] == 0:
        return "-"
    if c["lin"] is None or c["rot"] is None:
        return f"{c['diverged']} of {c['runs']} diverged"
    text = f"{_mm(c['lin'])} / {_mm(c['rot'])}"
    if c["margin"] is not None and c["margin"] < 0:
        text += f" (past limits, {c['margin']:+.2f} rad)"
    return text


def pose_tables(out: Path) -> str:
    """Per plant kind, one table: arms x controllers, defaults and tuned (with the factor)."""
    table = collect(out)
    choice = json.loads((out / "choice.json").read_text()) if (out / "choice.json").is_file() \
        else {}
    labels = list(contestants())
    arms = [a for a in ARMS if table[(a, labels[0], "defaults", "nominal")]["runs"]]
    lines = []
    for kind, plants in KINDS.items():
        lines += [f"**{kind}** ({', '.join(plants)}{'; the worse seed' if len(plants) > 1 else ''})"
                  ": defaults → tuned (factor)", "",
                  "| arm | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
        for arm in arms:
            cells = []
            for label in labels:
                pick = choice.get(arm, {}).get(label, {})
                note = "" if pick.get("feasible", True) else ", none feasible"
                d, t = table[(arm, label, "defaults", kind)], table[(arm, label, "tuned", kind)]
                cells.append(f"{_pair(d)} → {_pair(t)} (×{pick.get('scale', 1.0):g}{note})")
            lines.append(f"| {arm} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def pose_targets(out: Path, label: str = "pid+g+oc") -> str:
    """The issue's targets for one contestant per arm and plant kind (defaults, then tuned):
    pid's worst linear / rotational axis over its, below pid+g on both, inside the limits."""
    table = collect(out)
    lines = ["| arm | gains | plant | pid / ours: linear | rotational | below pid+g: linear | "
             "rotational | limit margin [rad] |", "|---|---|---|---|---|---|---|---|"]
    for arm in ARMS:
        for column in ("defaults", "tuned"):
            for kind in KINDS:
                mine = table[(arm, label, column, kind)]
                if not mine["runs"]:
                    continue
                cells = []
                for ref in ("pid", "pid+g"):
                    theirs = table.get((arm, ref, column, kind), {"lin": None, "rot": None})
                    for unit in ("lin", "rot"):
                        a, b = theirs[unit], mine[unit]
                        if a is None or b is None:
                            cells.append("-")
                        elif ref == "pid":
                            cells.append(f"{a / b:.0f}×" + ("" if a / b >= 10 else " ✗"))
                        else:
                            cells.append("yes" if b < a else f"no ({_mm(b)} vs {_mm(a)}) ✗")
                m = mine["margin"]
                div = f" ({mine['diverged']} diverged)" if mine["diverged"] else ""
                lines.append(f"| {arm} | {column} | {kind} | {' | '.join(cells)} | "
                             f"{'-' if m is None else f'{m:+.2f}'}"
                             f"{' ✗' if m is not None and m < 0 else ''}{div} |")
    return "\n".join(lines)


def pose_best(out: Path, label: str = "pid+g+oc") -> str:
    """Per arm and plant kind (tuned gains): the best contestant on the weighed worst axis
    among those that completed every run inside the limits, and ours against it."""
    table = collect(out)
    lines = ["| arm | " + " | ".join(KINDS) + " |", "|---|" + "---|" * len(KINDS)]
    for arm in ARMS:
        cells = []
        for kind in KINDS:
            ok = [(table[(arm, lab, "tuned", kind)]["rms"], lab) for lab in contestants()
                  if table[(arm, lab, "tuned", kind)]["rms"] is not None
                  and (table[(arm, lab, "tuned", kind)]["margin"] or 0.0) >= 0.0]
            mine = table[(arm, label, "tuned", kind)]["rms"]
            if not ok:
                cells.append("-")
                continue
            best, who = min(ok)
            rank = 1 + sum(v < (mine if mine is not None else float("inf")) for v, _ in ok)
            cells.append(f"{who} ({_mm(best)} mm weighed)" + (
                "" if who == label else
                f"; ours {'-' if mine is None else f'{mine / best:.3g}× it'}, #{rank}"))
        lines.append(f"| {arm} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_pose_report(out: Path, docs: Path) -> None:
    """Rewrite the pose contest's generated blocks of docs/comparison.md."""
    doc = docs / "comparison.md"
    text = doc.read_text(encoding="utf-8")
    for name, block in (("tables", pose_tables(out)), ("targets", pose_targets(out)),
                        ("best", pose_best(out))):
        marker = f"<!-- posecontest:{name} -->"
        if marker not in text:
            raise SystemExit(f"{doc} has no {marker} marker")
        text = re.sub(rf"({re.escape(marker)}\n).*?(<!-- /posecontest -->)",
                      lambda m, b=block: m.group(1) + b + "\n" + m.group(2), text,
                      flags=re.DOTALL)
    doc.write_text(text, encoding="utf-8")
    print(f"wrote {doc} (pose contest, factors 1 and {', '.join(f'{s:g}' for s in SCALES)})")


def write_report(out: Path, docs: Path) -> None:
    """Rewrite the generated block of docs/comparison.md and its figure."""
    doc = docs / "comparison.md"
    text = doc.read_text(encoding="utf-8") if doc.is_file() else \
        "# Contest\n\n<!-- contest:tables -->\n<!-- /contest -->\n"
    for name, block in (("tables", markdown(out)), ("targets", targets(out))):
        text = re.sub(rf"(<!-- contest:{name} -->\n).*?(<!-- /contest -->)",
                      lambda m, b=block: m.group(1) + b + "\n" + m.group(2), text,
                      flags=re.DOTALL)
    doc.write_text(text, encoding="utf-8")
    figure(out, docs / "images" / "comparison.png")
    print(f"wrote {doc} and docs/images/comparison.png")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="docs/comparison.md from the contest's CSVs")
    parser.add_argument("--out", default="results/contest", help="the contest's folder")
    parser.add_argument("--arms", help="comma-separated subset of the arms")
    add_task_options(parser)
    args = parser.parse_args()
    configure_from(args)
    if TASK["kind"] == "pose":
        write_pose_report(Path(args.out), REPO / "docs")
    else:
        write_report(Path(args.out), REPO / "docs")
