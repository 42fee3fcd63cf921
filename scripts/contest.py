"""The contest of controllers (docs/comparison.md): every bundled arm x every controller, with
its arm-scaled defaults and tuned with the same budget, on a nominal and on realistic plants.

Stages (each a resumable study under ``--out``; rerunning skips what is done):

1. ``defaults``: every arm, path (a circle through the start position fitted inside the
   workspace; a tilted 3-D circle too on 3-axis arms), controller and plant (nominal, realistic
   with two seeds: ±20 % masses and inertias, joint friction, the paper's encoders; MuJoCo with
   its joint limits), each controller with its defaults;
2. ``tuning``: on the nominal plant and the circle, each controller's main gains scaled by the
   same factors (``controller.gain_scale``: the registry's knob of each type: PID bandwidth,
   IK/OSC bandwidth, the paper's γ, the new rule's convergence rate); the best factor per arm
   is the lowest worst-axis second-half RMS among the runs that completed, crossed no joint
   limit and stayed within the torque budget (twice pid+g's largest joint RMS torque on that
   arm, defaults, nominal);
3. ``tuned``: the chosen gains on every path and plant.

``python scripts/contest.py --workers 2`` runs everything (about 40 min on 2 cores);
``python scripts/contest_report.py`` then writes the tables and figure of docs/comparison.md.

``--task pose`` is the pose contest (docs/comparison.md, "The pose contest"): the arms with at
least six joints (:data:`POSE_ARMS`) on a pose task (``x y z rx ry rz``) along the default path
of ``ocr run ARM --task pose`` (the circle fitted with the whole pose, the start orientation
held), :data:`POSE_CONTESTANTS` on :data:`POSE_PLANTS`, scored on the same weighed worst axis
(a radian as 0.1 m). It does not repeat a run: the tuned stage runs only the controllers whose
chosen factor is not 1 and only on the plants besides the nominal one (those rows are the
defaults' and the tuning's, :func:`tuned_rows`). ``--scales`` sets a smaller budget.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
from pathlib import Path

import numpy as np

from ocr.control.registry import CONTROLLERS
from ocr.experiments.presets import default_config, fit_circle
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks import ROTATION_SCALE
from ocr.robots import ROBOTS, RobotRef, load_robot
from ocr.sim.reach import check_reachable, estimate_workspace
from ocr.sim.trajectory_spec import make_trajectory
from ocr.studies import parse_study, run_study
from ocr.studies.scaling import scaled_gains

REPO = Path(__file__).resolve().parents[1]
ARMS = ["paper-arm", "planar-3dof", "planar-7", *(a for a in ROBOTS
                                                  if a not in ("paper-arm", "planar-3dof"))]
CONTESTANTS: dict[str, dict] = {
    "pid": {"type": "pid"},
    "pid+g": {"type": "pid+g"},
    "paper pid+oc": {"type": "pid+oc", "update": "gradient"},
    "pid+oc": {"type": "pid+oc"},
    "pid+g+oc": {"type": "pid+g+oc"},
    "ik+pd": {"type": "ik+pd"},
    "osc": {"type": "osc"},
}
"""Label → controller table (the registry fills in the arm's defaults): the paper's gradient
update, and the scale-free Gauss-Newton update without and with gravity feed-forward."""
PLANTS = {
    "nominal": {},
    "realistic-1": {"plant.mismatch": {"mass": 0.2, "inertia": 0.2, "seed": 1},
                    "plant.friction": {"viscous": 0.01, "coulomb": 0.02},
                    "plant.encoder": {"counts_per_rev": 318000,
                                      "velocity_from_positions": True}},
    "realistic-2": {"plant.mismatch": {"mass": 0.2, "inertia": 0.2, "seed": 2},
                    "plant.friction": {"viscous": 0.01, "coulomb": 0.02},
                    "plant.encoder": {"counts_per_rev": 318000,
                                      "velocity_from_positions": True}},
    "realistic-1f": {"plant.mismatch": {"mass": 0.2, "inertia": 0.2, "seed": 1},
                     "plant.friction": {"viscous": 0.01, "coulomb": 0.02, "effort_share": 0.02},
                     "plant.encoder": {"counts_per_rev": 318000,
                                       "velocity_from_positions": True}},
    "mujoco": {"plant.engine": "mujoco"},
}
"""Plants by label. ``realistic-1f`` is ``realistic-1`` with each joint's friction capped at 2 %
of its effort (per rad/s for the viscous part): the same plant on an arm whose joints are all
stronger than 1 N m (every bundled arm's), and a movable weak wrist on a random arm."""
SCALES = [0.25, 0.5, 2.0, 4.0]
"""Tuning factors besides 1 (the defaults): the same budget of five runs per arm and controller."""
POSE_ARMS = ["panda", "ur5", "ur10", "kinova", "z1", "xarm7"]
"""The pose contest's arms: the bundled ones with at least six joints that the pose task's
issue names (ur3 and talos_arm have six too)."""
POSE_CONTESTANTS = ["pid", "pid+g", "pid+g+oc", "osc", "ik+pd"]
POSE_PLANTS = ["nominal", "realistic-1", "realistic-2", "mujoco"]
TASK = {"kind": "position"}
"""The contest's task (``--task``); :func:`configure` sets it with the arms, contestants and
plants."""


def configure(task: str, arms: list[str] | None = None, controllers: list[str] | None = None,
              scales: list[float] | None = None) -> None:
    """Select the contest (module state shared with scripts/contest_report.py): ``"position"``
    (every arm, controller and plant) or ``"pose"`` (:data:`POSE_ARMS` ...), a subset of the
    arms or contestant labels, the tuning factors besides 1."""
    TASK["kind"] = task
    if task == "pose":
        ARMS[:] = POSE_ARMS
        for label in [k for k in CONTESTANTS if k not in POSE_CONTESTANTS]:
            del CONTESTANTS[label]
        for name in [k for k in PLANTS if k not in POSE_PLANTS]:
            del PLANTS[name]
    if arms:
        ARMS[:] = arms
    if controllers:
        for label in [k for k in CONTESTANTS if k not in controllers]:
            del CONTESTANTS[label]
    if scales:
        SCALES[:] = scales


def contestants() -> dict[str, dict]:
    """Every contestant, named for the CSV."""
    return {label: {"name": label.replace(" ", "-"), **table}
            for label, table in CONTESTANTS.items()}


def _tilted(robot, x_start: np.ndarray, radius: float, duration: float) -> dict | None:
    """A circle in a 45-degree tilted plane through the start position, fitted by halving."""
    for size in (radius, radius / 2, radius / 4):
        probe = make_trajectory({"type": "circle", "center": [0.0, 0.0, 0.0], "radius": size,
                                 "normal": [1.0, 0.0, 1.0]}, 3, x_start)
        center = x_start - probe(0.0).x
        table = {"type": "circle", "center": center.tolist(), "radius": size,
                 "normal": [1.0, 0.0, 1.0], "omega": 1.0}
        if not check_reachable(robot, make_trajectory(table, 3, x_start), duration):
            return table
    return None


def paths(duration: float) -> dict[tuple[str, str], dict]:
    """(arm, path) → trajectory table (a pose contest's: ``{"robot": ..., "trajectory": ...}``,
    the tables of ``ocr run ARM --task pose``, the start posture included)."""
    out: dict[tuple[str, str], dict] = {}
    if TASK["kind"] == "pose":
        for arm in ARMS:
            config = default_config(RobotRef.create(arm, task="pose"), duration=duration)
            out[(arm, "circle")] = {"robot": config.robot, "trajectory": config.trajectory}
        return out
    for arm in ARMS:
        robot = load_robot(arm)
        x_start = TaskKinematics(robot).position(robot.q_home)
        radius = round(0.1 * estimate_workspace(robot).r_max, 4)
        if robot.m >= 2:
            out[(arm, "circle")] = fit_circle(robot, x_start, radius, duration)[0]
        if robot.m == 3:
            tilted = _tilted(robot, x_start, radius, duration)
            if tilted is not None:
                out[(arm, "tilted")] = tilted
    return out


def _base(duration: float) -> dict:
    return {"experiment": {"duration": duration}, "control": {"sample_time": 1e-3},
            "plant": {"substeps": 2}, "robot": {"name": "paper-arm"}}


def _case_group(cases: dict[tuple[str, str], dict]) -> list[dict]:
    return [{"label": f"{arm}/{path}", "robot": {"name": arm}, "trajectory": table}
            if "trajectory" not in table else {"label": f"{arm}/{path}", **table}
            for (arm, path), table in cases.items()]


def _plant_group(names) -> list[dict]:
    return [{"label": name, **PLANTS[name]} for name in names]


def study_text(name: str, description: str, duration: float, cases, controllers, plants,
               scales=None) -> str:
    """A study file: cases (arm/path) x controllers (x gain scales) x plants."""
    grid: dict = {"case": _case_group(cases), "controller": list(controllers)}
    if scales:
        grid["controller.gain_scale"] = list(scales)
    grid["plant_kind"] = _plant_group(plants)
    return dumps_toml({"name": name, "description": description, "base": _base(duration),
                       "grid": grid})


def _float(row: dict, key: str) -> float | None:
    value = row.get(key, "")
    return float(value) if value not in ("", None) else None


def worst(row: dict, scale: float = ROTATION_SCALE) -> float | None:
    """Worst-axis second-half RMS of the true error [m] of a CSV row. Rotational axes (columns
    ``rms_rx_2nd_half`` ..., a pose contest's) count in metres as ``scale`` × their error in
    rad: the task's weights (``Task.weights * e``), 0.1 m per rad by default."""
    values = [_float(row, f"rms_{a}_2nd_half") for a in "xyz"]
    values += [None if _float(row, f"rms_r{a}_2nd_half") is None
               else scale * _float(row, f"rms_r{a}_2nd_half") for a in "xyz"]
    values = [v for v in values if v is not None]
    return max(values) if values and row["status"] == "completed" else None


def worst_of(row: dict, unit: str) -> float | None:
    """Worst second-half RMS over the linear (``"m"``) or rotational (``"rad"``) axes of a
    completed row, in that unit; None when it has none."""
    letters = ("x", "y", "z") if unit == "m" else ("rx", "ry", "rz")
    values = [_float(row, f"rms_{a}_2nd_half") for a in letters]
    values = [v for v in values if v is not None]
    return max(values) if values and row["status"] == "completed" else None


def feasible(row: dict, budget: float) -> bool:
    """Completed, no joint limit crossed, within the torque budget."""
    if row["status"] != "completed" or worst(row) is None:
        return False
    margin = _float(row, "limit_margin")
    tau = _float(row, "tau_rms_max")
    return (margin is None or margin >= 0.0) and tau is not None and tau <= budget


def run(args: argparse.Namespace) -> None:
    out = Path(args.out)
    cases = paths(args.duration)
    people = contestants()
    circles = {k: v for k, v in cases.items() if k[1] == "circle"}
    text = study_text("contest-defaults", "every arm x controller x plant, defaults",
                      args.duration, cases, people.values(), PLANTS)
    defaults = run_study(parse_study(text, source="contest-defaults"), out / "defaults",
                         workers=args.workers, progress=not args.quiet)
    text = study_text("contest-tuning", "gain scales per controller, nominal plant, circle",
                      args.duration, circles, people.values(), ["nominal"], SCALES)
    tuning = run_study(parse_study(text, source="contest-tuning"), out / "tuning",
                       workers=args.workers, progress=not args.quiet)
    choice = choose(defaults.rows, tuning.rows)
    (out / "choice.json").write_text(json.dumps(choice, indent=1, sort_keys=True) + "\n")
    pose = TASK["kind"] == "pose"
    for arm in ARMS:
        arm_cases = {k: v for k, v in cases.items() if k[0] == arm}
        if not arm_cases:
            continue
        robot = load_robot(arm)
        tables = []
        for label, table in people.items():
            entry = choice[arm][label]
            if pose and entry["scale"] == 1.0:
                continue  # the defaults' rows (tuned_rows)
            if pose:  # the pose task's defaults at the case's start, scaled
                (case,) = arm_cases.values()
                data = {**_base(args.duration), **case, "controllers": [table]}
                tables.append(scaled_gains(data, table, entry["scale"], f"{arm}/{label}"))
                continue
            ctype = CONTROLLERS[table["type"]]
            given = {k: v for k, v in table.items() if k not in ("name", "type")}
            gains = ctype.scaled(robot, given, entry["scale"])
            tables.append({"name": table["name"], "type": table["type"], **gains})
        if not tables:
            continue
        plants = [p for p in PLANTS if p != "nominal"] if pose else PLANTS
        text = study_text(f"contest-tuned-{arm}", f"tuned gains on {arm}", args.duration,
                          arm_cases, tables, plants)
        run_study(parse_study(text, source=f"contest-tuned-{arm}"), out / "tuned" / arm,
                  workers=args.workers, progress=not args.quiet)


def choose(defaults: list[dict], tuning: list[dict]) -> dict:
    """The tuned scale per arm and controller label (see the module docstring)."""
    labels = {t["name"]: label for label, t in contestants().items()}
    out: dict = {}
    nominal = [r for r in defaults
               if r["plant_kind"] == "nominal" and r["case"].endswith("/circle")]
    for arm in ARMS:
        rows = [r for r in nominal if r["case"] == f"{arm}/circle"]
        ref = [r for r in rows if r["controller"] == "pid+g"]
        tau_ref = _float(ref[0], "tau_rms_max") if ref else None
        budget = 2.0 * tau_ref if tau_ref else math.inf
        for name, label in labels.items():
            candidates = [(1.0, r) for r in rows if r["controller"] == name]
            candidates += [(float(r["controller.gain_scale"]), r) for r in tuning
                           if r["case"] == f"{arm}/circle" and r["controller"] == name]
            ok = [(worst(r), s) for s, r in candidates if feasible(r, budget)]
            best = min(ok) if ok else None
            out.setdefault(arm, {})[label] = {
                "scale": best[1] if best else 1.0, "feasible": bool(ok),
                "budget_tau_rms": None if math.isinf(budget) else budget}
    return out


def tuned_rows(out: Path, arm: str, choice: dict) -> list[dict]:
    """The rows of the tuned gains on one arm: the tuned study's, and in a pose contest (which
    does not repeat a run) the defaults' of the controllers left at 1 and the tuning's nominal
    rows at the chosen factor."""
    rows = _rows(out / "tuned" / arm / "results.csv")
    if TASK["kind"] != "pose":
        return rows
    names = {t["name"]: label for label, t in contestants().items()}
    picked = {name: choice.get(arm, {}).get(label, {}).get("scale", 1.0)
              for name, label in names.items()}
    mine = [r for r in _rows(out / "defaults" / "results.csv") if r["case"].startswith(f"{arm}/")]
    rows += [r for r in mine if r["controller"] in picked and picked[r["controller"]] == 1.0]
    rows += [r for r in _rows(out / "tuning" / "results.csv")
             if r["case"].startswith(f"{arm}/") and r["controller"] in picked
             and picked[r["controller"]] != 1.0
             and float(r["controller.gain_scale"]) == picked[r["controller"]]]
    return rows


def _rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def cell(rows: list[dict]) -> dict:
    """Pooled figures of the rows of one arm x controller x plant kind (paths and seeds):
    ``rms`` the worst weighed axis [m], ``lin`` / ``rot`` the worst linear [m] / rotational
    [rad] axis (None: not every run completed, or the task has none)."""
    done = [r for r in rows if r["status"] == "completed"]
    errs = [worst(r) for r in done]
    kinds = {u: [worst_of(r, u) for r in done] for u in ("m", "rad")}
    kinds = {u: max(v) if v and None not in v and len(done) == len(rows) else None
             for u, v in kinds.items()}
    margins = [_float(r, "limit_margin") for r in rows]
    margins = [m for m in margins if m is not None]
    return {
        "runs": len(rows), "diverged": sum(r["status"] != "completed" for r in rows),
        "rms": max(errs) if errs and len(done) == len(rows) else None,
        "lin": kinds["m"], "rot": kinds["rad"],
        "tau": max((_float(r, "tau_rms_max") or 0.0) for r in done) if done else None,
        "sat": statistics.fmean(_float(r, "saturation_fraction") or 0.0 for r in done)
        if done else None,
        "margin": min(margins) if margins else None,
    }


def add_task_options(parser: argparse.ArgumentParser) -> None:
    """``--task``, ``--controllers`` and ``--scales`` (shared with contest_report.py)."""
    parser.add_argument("--task", choices=("position", "pose"), default="position")
    parser.add_argument("--controllers", help="comma-separated subset of the contestants")
    parser.add_argument("--scales", help="comma-separated tuning factors besides 1 "
                        f"(default {','.join(f'{s:g}' for s in SCALES)})")


def configure_from(args: argparse.Namespace) -> None:
    """:func:`configure` from the parsed options."""
    def split(text):
        return [a.strip() for a in text.split(",") if a.strip()] if text else None

    configure(args.task, split(args.arms), split(args.controllers),
              [float(s) for s in split(args.scales)] if args.scales else None)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/contest")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--arms", help="comma-separated subset of the arms (a quick check)")
    add_task_options(parser)
    args = parser.parse_args(argv)
    configure_from(args)
    run(args)
    print(f"done; write the report with `python scripts/contest_report.py --out {args.out}"
          f"{' --task pose' if args.task == 'pose' else ''}`")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
