"""The contest on the random-arm family (docs/comparison.md, "Random arms"): arms nobody tuned
for, each controller with its defaults, on the path `ocr run ARM` fits, nominal, realistic and
MuJoCo plants.

``python scripts/family_contest.py --workers 2`` writes ``results/family/study.toml`` (the
arms' fitted paths and start postures, so the study is reproducible as it stands), runs it as a
resumable study in ``results/family`` and prints the pass rates; ``--report`` rewrites the
generated block of docs/comparison.md from the CSV. ``--count``, ``--duration`` and
``--controllers`` shrink it for a quick look; ``--start 100`` takes the arms from seed 100
on, a slice nobody looked at while the defaults were made (seeds 0-99 were).

The arms: ``random-0`` ... ``random-{count-1}`` from their bent homes, and ``random-SEED-zero``
(q = 0, stretched and singular) of every straight arm among them, whose default start ocr
moves. A run passes (the issue's targets) when ``pid+g+oc`` completed, is at least 10x below
``pid``'s worst-axis second-half RMS, below ``pid+g``'s, and no joint went past its limits by
more than 1e-3 rad or m.

``--task pose --min-joints 6`` is the pose task's contest on the family (docs/comparison.md,
"Random arms on the pose task"): the first ``--count`` bent-home arms with at least six joints,
each on the path ``ocr run ARM --task pose`` fits (its circle with the start orientation held),
scored on the worst linear axis [m] and the worst rotational axis [rad] separately: a pass is
at least 10x below ``pid`` on both, below ``pid+g`` on both, and inside the limits.
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import tomllib
from contest import PLANTS, REPO, _rows, worst, worst_of

from ocr.exceptions import ConfigError, OcrError
from ocr.experiments.presets import default_config
from ocr.experiments.toml_writer import dumps_toml
from ocr.robots import ROBOTS, RobotRef
from ocr.robots.random_arm import random_arm, random_family
from ocr.studies import parse_study, run_study

CONTROLLERS = ["pid+g+oc", "pid", "pid+g", "osc"]
FAMILY_PLANTS = ["nominal", "realistic-1", "realistic-1f", "mujoco"]
GROUPS = {
    "random, bent home": lambda a: a.startswith("random-") and not a.endswith("-zero"),
    "random, from q = 0 (straight)": lambda a: a.startswith("random-") and a.endswith("-zero"),
    "bundled": lambda a: not a.startswith("random-"),
}
"""The rows of the pass-rate table."""
LIMIT_TOLERANCE = 1e-3
"""[rad or m] past a joint limit (the run reports' threshold)."""
TASK = {"kind": "position"}
"""The family contest's task (``--task``)."""
POSE_CLASSES = ("did not complete", "worse than pid", "past a joint limit",
                "under 10x pid (position)", "under 10x pid (rotation)",
                "above pid+g (position)", "above pid+g (rotation)")
"""The pose task's failure classes, in the order they are tested."""


def pose_arms(count: int, min_joints: int, offset: int = 0) -> list[str]:
    """The first ``count`` arms of the family (bent homes) with at least ``min_joints``
    joints, after the first ``offset`` of them."""
    out, seed = [], 0
    while len(out) < count + offset:
        if len(random_arm(seed).kinds) >= min_joints:
            out.append(f"random-{seed}")
        seed += 1
    return out[offset:]


def arms(count: int, bundled: bool = False, start: int = 0) -> list[str]:
    """The family's arms from seed ``start``: bent homes, and q = 0 of the straight ones (and
    the bundled arms)."""
    names = random_family(count, start)
    zero = [f"{n}-zero" for s, n in enumerate(names, start) if random_arm(s).singular_at_zero]
    return names + zero + (list(ROBOTS) if bundled else [])


def cases(names: list[str], duration: float) -> list[dict]:
    """One case per arm: the path and start posture `ocr run ARM` chooses (`ocr run ARM
    --task pose` in a pose contest: its robot table whole)."""
    out = []
    pose = TASK["kind"] == "pose"
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                config = default_config(RobotRef.create(name, task="pose") if pose else name,
                                        duration=duration)
            except ConfigError as exc:  # ocr run ARM refuses it in one line: no case
                print(f"refused: {exc}", file=sys.stderr)
                continue
        robot = config.robot if pose else {
            "name": name, **{k: v for k, v in config.robot.items() if k == "q0"}}
        out.append({"label": name, "robot": robot, "trajectory": config.trajectory})
    return out


def study_text(names: list[str], duration: float, controllers: list[str],
               plants: list[str], settings: dict[str, Any] | None = None) -> str:
    """The study file of the contest on the family; ``settings`` (controller keys) go to
    pid+g+oc, which keeps its name (a variant of the defaults, compared in the same rows)."""
    if settings:
        controllers = [{"name": c, "type": c, **settings} if c == "pid+g+oc" else c
                       for c in controllers]
    grid = {"case": cases(names, duration), "controller": controllers,
            "plant_kind": [{"label": p, **PLANTS[p]} for p in plants]}
    base = {"experiment": {"duration": duration}, "control": {"sample_time": 1e-3},
            "plant": {"substeps": 2}, "robot": {"name": names[0]}}
    return dumps_toml({"name": "random-family-pose" if TASK["kind"] == "pose" else "random-family",
                       "description": "random arms x controllers x plants, defaults",
                       "base": base, "grid": grid})


def _past_limits(row: dict) -> bool:
    margin = row.get("limit_margin", "")
    return margin not in ("", None) and float(margin) < -LIMIT_TOLERANCE


def pose_verdict(mine: dict, pid: dict, pidg: dict | None) -> str:
    """"pass" or the first of :data:`POSE_CLASSES` that applies to pid+g+oc's row."""
    ours = {u: worst_of(mine, u) for u in ("m", "rad")}
    theirs = {u: worst_of(pid, u) for u in ("m", "rad")}
    gravity = {u: worst_of(pidg, u) if pidg is not None else None for u in ("m", "rad")}
    if None in ours.values():
        return "did not complete"
    if any(theirs[u] is not None and ours[u] > theirs[u] for u in ours):
        return "worse than pid"
    if _past_limits(mine):
        return "past a joint limit"
    for unit, kind in (("m", "position"), ("rad", "rotation")):
        if theirs[unit] is not None and ours[unit] * 10 > theirs[unit]:
            return f"under 10x pid ({kind})"
    for unit, kind in (("m", "position"), ("rad", "rotation")):
        if gravity[unit] is not None and ours[unit] > gravity[unit]:
            return f"above pid+g ({kind})"
    return "pass"


def verdicts(rows: list[dict]) -> dict[tuple[str, str], str]:
    """(arm, plant) -> "pass" or the failure class of pid+g+oc."""
    by = {(r["case"], r["plant_kind"], r["controller"]): r for r in rows}
    if TASK["kind"] == "pose":
        return {(arm, plant): pose_verdict(by[(arm, plant, "pid+g+oc")], by[(arm, plant, "pid")],
                                           by.get((arm, plant, "pid+g")))
                for arm, plant in sorted({(r["case"], r["plant_kind"]) for r in rows})
                if (arm, plant, "pid+g+oc") in by and (arm, plant, "pid") in by}
    out = {}
    for arm, plant in sorted({(r["case"], r["plant_kind"]) for r in rows}):
        mine, pid, pidg = (by.get((arm, plant, c)) for c in ("pid+g+oc", "pid", "pid+g"))
        if mine is None or pid is None:
            continue
        ours, theirs = worst(mine), worst(pid)
        gravity = worst(pidg) if pidg is not None else None
        if ours is None:
            out[(arm, plant)] = "did not complete"
        elif theirs is not None and ours > theirs:
            out[(arm, plant)] = "worse than pid"
        elif _past_limits(mine):
            out[(arm, plant)] = "past a joint limit"
        elif theirs is not None and ours * 10 > theirs:
            out[(arm, plant)] = "under 10x pid"
        elif gravity is not None and ours > gravity:
            out[(arm, plant)] = "above pid+g"
        else:
            out[(arm, plant)] = "pass"
    return out


def best_other(rows: list[dict], arm: str, plant: str) -> tuple[str, float] | None:
    """The controller with the lowest worst-axis RMS on (arm, plant) among the completed."""
    done = [(worst(r), r["controller"]) for r in rows
            if r["case"] == arm and r["plant_kind"] == plant and worst(r) is not None]
    return (min(done)[1], min(done)[0]) if done else None


def pose_summary(rows: list[dict]) -> str:
    """Markdown of a pose contest: pass rate and failure classes per plant, then every arm's
    worst linear [mm] / rotational [mrad] axis per controller with its verdict."""
    found = verdicts(rows)
    lines = ["| plant | arms | pass | " + " | ".join(POSE_CLASSES) + " |",
             "|---|---|---|" + "---|" * len(POSE_CLASSES)]
    for plant in sorted({p for _, p in found}, key=FAMILY_PLANTS.index):
        counts = Counter(v for (a, p), v in found.items() if p == plant)
        total = sum(counts.values())
        lines.append(f"| {plant} | {total} | {counts['pass']} ({counts['pass'] / total:.0%}) | "
                     + " | ".join(str(counts[k]) for k in POSE_CLASSES) + " |")
    controllers = [c for c in CONTROLLERS if any(r["controller"] == c for r in rows)]
    lines += ["", "| arm | joints | plant | " + " | ".join(controllers)
              + " | pid+g+oc saturated [%] | verdict |",
              "|---|---|---|" + "---|" * len(controllers) + "---|---|"]
    by = {(r["case"], r["plant_kind"], r["controller"]): r for r in rows}

    def both(r):
        if r is None:
            return "-"
        lin, rot = worst_of(r, "m"), worst_of(r, "rad")
        if lin is None or rot is None:
            return r["status"]
        return (f"{1e3 * lin:.3g} / {1e3 * rot:.3g}"
                + (" (past limits)" if _past_limits(r) else ""))

    for (arm, plant), verdict in sorted(found.items(),
                                        key=lambda k: (int(k[0][0].split("-")[1]), k[0][1])):
        mine = by[(arm, plant, "pid+g+oc")]
        sat = mine.get("saturation_fraction", "")
        lines.append(f"| {arm} | {mine['n']} | {plant} | "
                     + " | ".join(both(by.get((arm, plant, c))) for c in controllers)
                     + f" | {'-' if sat == '' else f'{100 * float(sat):.0f}'} | {verdict} |")
    return "\n".join(lines)


def summary(rows: list[dict]) -> str:
    """Markdown: pass rates per plant, failure classes, and the arms where ours loses."""
    if TASK["kind"] == "pose":
        return pose_summary(rows)
    found = verdicts(rows)
    lines = ["| arms | plant | runs | pass | did not complete | worse than pid | past a limit | "
             "under 10x pid | above pid+g |", "|---|---|---|---|---|---|---|---|---|"]
    for group, member in GROUPS.items():
        for plant in sorted({p for _, p in found}, key=FAMILY_PLANTS.index):
            counts = Counter(v for (a, p), v in found.items() if p == plant and member(a))
            total = sum(counts.values())
            if not total:
                continue
            lines.append(f"| {group} | {plant} | {total} | {counts['pass']} "
                         f"({counts['pass'] / total:.0%}) | "
                         + " | ".join(str(counts[k]) for k in (
                             "did not complete", "worse than pid", "past a joint limit",
                             "under 10x pid", "above pid+g")) + " |")
    lines += ["", "| arm | plant | pid+g+oc | pid | pid+g | best [mm] | class |",
              "|---|---|---|---|---|---|---|"]
    by = {(r["case"], r["plant_kind"], r["controller"]): r for r in rows}

    def mm(arm, plant, c):
        r = by.get((arm, plant, c))
        value = worst(r) if r else None
        return "-" if value is None else f"{1e3 * value:.3g}"

    for (arm, plant), verdict in sorted(found.items()):
        if verdict == "pass":
            continue
        best = best_other(rows, arm, plant)
        lines.append(f"| {arm} | {plant} | {mm(arm, plant, 'pid+g+oc')} | {mm(arm, plant, 'pid')}"
                     f" | {mm(arm, plant, 'pid+g')} | "
                     f"{'-' if best is None else f'{best[0]} {1e3 * best[1]:.3g}'} | {verdict} |")
    return "\n".join(lines)


def report(folders: list[Path]) -> None:
    """Rewrite the generated block of docs/comparison.md from the studies' CSVs."""
    doc = REPO / "docs" / "comparison.md"
    text = doc.read_text(encoding="utf-8")
    block = summary([r for out in folders for r in _rows(out / "results.csv")])
    word = "family-pose" if TASK["kind"] == "pose" else "family"
    begin, end = f"<!-- {word}-begin -->", f"<!-- {word}-end -->"
    if begin not in text:
        raise SystemExit(f"{doc} has no {begin} marker")
    text = re.sub(f"{begin}.*?{end}", lambda _: f"{begin}\n{block}\n{end}", text, flags=re.S)
    doc.write_text(text, encoding="utf-8")
    print(f"wrote {doc}")


def _settings(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` items as a table, each value read as TOML (a bare word as a string)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r} is not KEY=VALUE (e.g. --set guard_window=1.5)")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/family")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--start", type=int, default=0,
                        help="first seed (--start 100: a slice held out from the development "
                        "of the defaults, which used seeds 0-99)")
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--plants", default=",".join(FAMILY_PLANTS))
    parser.add_argument("--bundled", action="store_true", help="the bundled arms as well")
    parser.add_argument("--report", action="store_true", help="only rewrite the docs block")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a pid+g+oc setting (a controller key, the value in TOML: "
                        "--set guard_window=1.5); repeatable")
    parser.add_argument("--task", choices=("position", "pose"), default="position")
    parser.add_argument("--min-joints", type=int, default=6,
                        help="a pose contest's arms: at least this many joints")
    parser.add_argument("--offset", type=int, default=0,
                        help="a pose contest's arms: after the first OFFSET (a second sample "
                        "in another --out; --report takes the folders comma-separated)")
    args = parser.parse_args(argv)
    TASK["kind"] = args.task
    try:
        settings = _settings(args.set)
    except ValueError as exc:
        print(f"family_contest: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if not args.report:
        out.mkdir(parents=True, exist_ok=True)
        study = out / "study.toml"
        names = (pose_arms(args.count, args.min_joints, args.offset) if args.task == "pose"
                 else arms(args.count, args.bundled, args.start))
        if not study.exists():
            text = study_text(names, args.duration, args.controllers.split(","),
                              args.plants.split(","), settings)
            try:  # a bad --set is refused before the study file is written
                if settings:
                    parse_study(text, source="--set").runs()
            except OcrError as exc:
                print(f"family_contest: {exc}", file=sys.stderr)
                return 2
            study.write_text(text, encoding="utf-8")
        try:
            run_study(parse_study(study.read_text(encoding="utf-8"), source=str(study)),
                      out / "study", workers=args.workers, progress=not args.quiet)
        except OcrError as exc:
            print(f"family_contest: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted: the rows so far are kept; rerun the same command to resume",
                  file=sys.stderr)
            return 130
        rows = _rows(out / "study" / "results.csv")
        print(summary(rows))
        failed = [r for r in rows if r.get("status") == "error"]
        if failed:  # a run that could not be built (e.g. a --set value its gains refuse)
            print(f"family_contest: {len(failed)} runs failed; the first: {failed[0]['message']}",
                  file=sys.stderr)
            return 1
        return 0
    report([Path(p) / "study" for p in args.out.split(",")])
    return 0


if __name__ == "__main__":
    sys.exit(main())
