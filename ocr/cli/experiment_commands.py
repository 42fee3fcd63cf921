"""``ocr run`` (a configuration file, or any arm with defaults) and ``ocr reproduce`` (the
paper's experiment)."""

from __future__ import annotations

import argparse
import sys
from importlib.resources import files
from pathlib import Path

from ocr.cli.common import add_robot_arguments, parse_floats, parse_lock
from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig, load_config, parse_config
from ocr.experiments.factory import CONTROLLER_TYPES
from ocr.experiments.toml_writer import dumps_toml

__all__ = ["default_config_for_robot", "register"]

PAPER_CONFIG = "configs/paper.toml"
TRAJECTORIES = ("circle", "figure8", "minjerk", "paper", "hold")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``reproduce``."""
    p = sub.add_parser("run", help="run a tracking experiment from a TOML file, or on any arm "
                       "(built-in name or URDF) with working defaults")
    add_robot_arguments(p)
    p.add_argument("--q0", metavar="Q1,Q2,...", help="initial joint values [rad] (default home)")
    p.add_argument("--controller", default="pid,pid+oc",
                   help=f"comma-separated controllers among {', '.join(CONTROLLER_TYPES)} "
                   "(default pid,pid+oc)")
    p.add_argument("--trajectory", choices=TRAJECTORIES, default="circle",
                   help="desired motion (default: a circle through the home position)")
    p.add_argument("--radius", type=float, help="circle radius [m] (default: 10%% of reach)")
    p.add_argument("--duration", type=float, help="simulated time [s] (default 10, or the "
                   "configuration's)")
    p.add_argument("--sample-time", type=float, default=None, help="control period [s]")
    p.add_argument("--torque-limit", type=float, default=None, help="torque bound [N m]")
    _add_output_arguments(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("reproduce", help="the paper's experiment: PID alone and PID + optimal "
                       "control on the 2-dof arm, comparison table, figures and summary")
    p.add_argument("--duration", type=float, help="simulated time [s] (default 20, the paper's)")
    _add_output_arguments(p, default_out="results/paper")
    p.set_defaults(func=cmd_reproduce)


def _add_output_arguments(p: argparse.ArgumentParser, default_out: str | None = None) -> None:
    p.add_argument("--out", default=default_out, help="results folder" + (
        f" (default {default_out})" if default_out else " (default results/<name>)"))
    p.add_argument("--overwrite", action="store_true", help="replace an existing results folder")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--strict", action="store_true", help="refuse an unreachable trajectory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        from ocr.viz import add_viz_arguments
    except ImportError:  # pragma: no cover - visualisation not installed
        return
    add_viz_arguments(p)


def paper_config() -> ExperimentConfig:
    """The bundled configuration of the paper's experiment."""
    resource = files("ocr.experiments").joinpath(PAPER_CONFIG)
    return parse_config(resource.read_text(encoding="utf-8"), source="paper.toml")


def default_config_for_robot(args: argparse.Namespace) -> ExperimentConfig:
    """An experiment on any arm: a circle through its home position, sized to its reach."""
    from ocr.kinematics import TaskKinematics
    from ocr.robots import load_robot
    from ocr.sim.reach import estimate_workspace

    robot = load_robot(args.robot, frame=args.frame, axes=args.axes, lock=parse_lock(args.lock))
    is_path = Path(args.robot).suffix or "/" in args.robot
    robot_table = {"path" if is_path else "name": str(Path(args.robot).resolve())
                   if is_path else args.robot, "frame": robot.frame, "axes": robot.axes}
    if args.lock is not None:
        robot_table["lock"] = parse_lock(args.lock)
    if args.gravity:
        robot_table["gravity"] = parse_floats(args.gravity, "--gravity", 3)
    if args.q0:
        robot_table["q0"] = parse_floats(args.q0, "--q0", robot.nv)
    x_home = TaskKinematics(robot).position(robot.q_home if not args.q0 else
                                            _q0(robot, robot_table["q0"]))
    reach = estimate_workspace(robot).r_max
    radius = args.radius or round(0.1 * reach, 4)
    plane = [0, robot.m - 1]
    if args.trajectory in ("circle", "figure8") and robot.m >= 2:
        center = list(x_home)
        center[plane[0]] -= radius if args.trajectory == "circle" else 0.0
        key = "radius" if args.trajectory == "circle" else "size"
        trajectory = {"type": args.trajectory, "center": center, key: radius, "plane": plane,
                      "omega": 1.0}
    elif args.trajectory == "paper":
        trajectory = {"type": "paper"}
    elif args.trajectory == "hold":
        trajectory = {"type": "constant"}
    else:
        offset = [radius] + [0.0] * (robot.m - 1)
        trajectory = {"type": "minjerk", "relative": True, "duration": 4.0,
                      "waypoints": [[0.0] * robot.m, offset, [0.0] * robot.m]}
    controllers = [c.strip() for c in args.controller.split(",") if c.strip()]
    bad = [c for c in controllers if c not in CONTROLLER_TYPES]
    if bad or not controllers:
        raise ConfigError(f"unknown controller {', '.join(bad) or '(none)'}; choose among "
                          f"{', '.join(CONTROLLER_TYPES)}")
    control = {"sample_time": 1e-3 if args.sample_time is None else args.sample_time}
    if args.torque_limit is not None:
        control["torque_limit"] = args.torque_limit
    data = {
        "experiment": {"name": robot.name,
                       "duration": 10.0 if args.duration is None else args.duration},
        "robot": robot_table, "control": control,
        "controllers": [{"name": name, "type": name} for name in controllers],
        "trajectory": trajectory, "plant": {"substeps": 2},
    }
    return parse_config(dumps_toml(data), source=f"{robot.name} (generated)")


def _q0(robot, values):
    import numpy as np
    import pinocchio as pin

    return pin.integrate(robot.model, pin.neutral(robot.model), np.asarray(values, dtype=float))


def cmd_run(args: argparse.Namespace) -> int:
    if args.robot.endswith(".toml"):
        config = load_config(args.robot)
    else:
        config = default_config_for_robot(args)
    out = args.out or config.output.get("dir") or f"results/{config.name}"
    return _run_and_report(config, args, out)


def cmd_reproduce(args: argparse.Namespace) -> int:
    return _run_and_report(paper_config(), args, args.out)


def _run_and_report(config: ExperimentConfig, args: argparse.Namespace, out: str) -> int:
    from ocr.experiments.results import check_writable
    from ocr.experiments.runner import run_experiment, save_experiment
    from ocr.experiments.summary import comparison_table

    check_writable(out, overwrite=args.overwrite)  # fail before a long run, not after
    run = run_experiment(config, duration=args.duration, progress=not args.quiet,
                         strict=args.strict or None)
    print(f"{config.name}: {run.robot.name}, axes {run.robot.axes}, frame {run.robot.frame}, "
          f"{run.results[next(iter(run.results))].t[-1]:.2f} s simulated")
    print(comparison_table(run.summaries, run.robot.axes))
    path = save_experiment(run, out, overwrite=args.overwrite,
                           plots=not args.no_plots and config.output.get("plots", True))
    print(f"results written to {path}")
    if getattr(args, "viz", False) or getattr(args, "html", None):
        from ocr.viz import visualize_from_args

        name = list(run.results)[-1]
        visualize_from_args(args, run.robot, run.results[name])
    if run.interrupted:
        print("interrupted: the results hold what was computed", file=sys.stderr)
        return 130
    diverged = [n for n, r in run.results.items() if r.status == "diverged"]
    for name in diverged:
        print(f"{name}: {run.results[name].message}", file=sys.stderr)
    return 1 if diverged else 0
