"""Tables and figure of docs/comparison.md from the contest's CSVs (scripts/contest.py).

Every number in the document comes from ``results/contest``: ``python scripts/contest_report.py
[--out results/contest]`` rewrites the generated block and the figure after the studies.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from contest import ARMS, REPO, _rows, cell, contestants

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
    for column, rows_of in (("defaults", lambda arm: defaults),
                            ("tuned", lambda arm: _rows(out / "tuned" / arm / "results.csv"))):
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
    args = parser.parse_args()
    if args.arms:
        ARMS[:] = [a.strip() for a in args.arms.split(",") if a.strip()]
    write_report(Path(args.out), REPO / "docs")
