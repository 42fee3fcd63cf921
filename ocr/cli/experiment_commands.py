"""``ocr run`` (a configuration file, or any arm with defaults) and ``ocr reproduce`` (the
paper's experiment)."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from ocr.cli.common import add_robot_arguments, parse_floats, positive_int, robot_ref_from_args
from ocr.cli.viz_args import add_viz_arguments
from ocr.control.registry import CONTROLLERS
from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig, load_config, select_controllers
from ocr.experiments.presets import TRAJECTORIES, default_config, paper_config
from ocr.experiments.schema import ENGINES, default
from ocr.sim.budget import MAX_SAMPLES, check_duration
from ocr.tables import format_table

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``reproduce``."""
    p = sub.add_parser("run", help="run a tracking experiment from a TOML file, or on any arm "
                       "(built-in name or URDF) with working defaults")
    add_robot_arguments(p)
    p.add_argument("--task", metavar="TASK", help="what the frame tracks: position (default), "
                   "orientation or pose; --axes then takes x y z rx ry rz, e.g. --task pose "
                   "--axes 'xyz rx ry rz' (default: the position axes and the rotation axes "
                   "the frame turns about)")
    p.add_argument("--q0", metavar="Q1,Q2,...", help="initial joint values [rad, or m for a "
                   "prismatic joint], comma- or space-separated, e.g. --q0 -0.1,0.2 or --q0 "
                   "-0.1 0.2 (default home)")
    p.add_argument("--controller", metavar="NAME,...",
                   help=f"comma-separated controller types among {', '.join(CONTROLLERS)} "
                   "(default pid,pid+oc; `ocr controllers` lists them with their gains). With "
                   "a file: which of its controllers run, by name or type (default all); a type "
                   "the file does not have runs with its defaults and the file's [pid]/"
                   "[optimal] tables")
    p.add_argument("--trajectory", choices=TRAJECTORIES,
                   help="desired motion (default: a circle through the start position)")
    p.add_argument("--radius", type=float, help="circle radius [m] (default: 10%% of the "
                   "estimated reach)")
    p.add_argument("--duration", type=float, help="simulated time [s] (default "
                   f"{default('experiment.duration'):g}, or the configuration's)")
    p.add_argument("--sample-time", type=float, default=None, help="control period [s] "
                   f"(default {default('control.sample_time'):g})")
    p.add_argument("--torque-limit", type=float, default=None, help="torque bound [N m, "
                   "or N for a prismatic joint] (default the URDF's effort limits)")
    _add_plant_argument(p)
    _add_output_arguments(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("reproduce", help="the paper's experiment: PID alone and PID + optimal "
                       "control on the 2-dof arm, comparison table, figures and summary")
    p.add_argument("--duration", type=float, help="simulated time [s] (default 20, the paper's)")
    _add_plant_argument(p)
    _add_output_arguments(p, default_out="results/paper")
    p.set_defaults(func=cmd_reproduce)


def _add_plant_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", choices=ENGINES, help="plant engine (default the configuration's, "
                   "else pinocchio; mujoco needs `pip install \"ocr-control[mujoco]\"`, and "
                   "enforces joint limits)")


def with_engine(config: ExperimentConfig, engine: str | None) -> ExperimentConfig:
    """The configuration with ``[plant] engine`` replaced (None: unchanged)."""
    if engine is None:
        return config
    return dataclasses.replace(config, plant={**config.plant, "engine": engine})


def _add_output_arguments(p: argparse.ArgumentParser, default_out: str | None = None) -> None:
    p.add_argument("--out", default=default_out, help="results folder" + (
        f" (default {default_out})" if default_out else " (default results/<name>)"))
    p.add_argument("--overwrite", action="store_true", help="replace an existing results folder")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--strict", action="store_true", help="refuse a trajectory that leaves the "
                   "workspace or cannot be followed inside the joint limits (else a warning)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--max-samples", type=positive_int, metavar="N", help="raise the cap on a "
                   f"run's samples (default {MAX_SAMPLES:.0e}, with its log's memory)")
    p.add_argument("--detail", action="store_true", help="also print the per-axis errors, the "
                   "per-joint torques and the redundancy metrics (every figure is in "
                   "summary.json)")
    add_viz_arguments(p)


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    """The experiment ``ocr run`` was asked for: a configuration file, or the default one for
    an arm (the command line's strings parsed into typed values first)."""
    controllers = None if args.controller is None else \
        [c.strip() for c in args.controller.split(",") if c.strip()]
    if args.robot.endswith(".toml"):
        _refuse_arm_options(args)
        config = load_config(args.robot)
        if controllers is None:
            return config
        config, added = select_controllers(config, controllers)
        for line in added:
            print(line, file=sys.stderr)
        return config
    ref = robot_ref_from_args(args)
    q0 = None
    if args.q0:
        q0 = parse_floats(args.q0, "--q0", ref.load().nv)
    return default_config(ref, controllers=("pid", "pid+oc") if controllers is None
                          else controllers, trajectory=args.trajectory or "circle",
                          radius=args.radius, duration=args.duration,
                          sample_time=args.sample_time, torque_limit=args.torque_limit, q0=q0)


def _check_duration(args: argparse.Namespace) -> None:
    """``--duration`` refused before anything is built, in the words of every bad duration."""
    if args.duration is not None:
        check_duration(args.duration, "--duration")


_ARM_OPTIONS = {"q0": "[robot] q0", "frame": "[robot] frame", "axes": "[robot] axes",
                "task": "[robot] task",
                "lock": "[robot] lock", "gravity": "[robot] gravity",
                "trajectory": "[trajectory]", "radius": "[trajectory]",
                "sample_time": "[control] sample_time", "torque_limit": "[control] torque_limit"}


def _refuse_arm_options(args: argparse.Namespace) -> None:
    """Options that build the default experiment of an arm mean nothing with a file: refused,
    naming the key of the file to edit instead (never silently ignored)."""
    for option, key in _ARM_OPTIONS.items():
        if getattr(args, option, None) is not None:
            flag = "--" + option.replace("_", "-")
            raise ConfigError(f"{flag} sets up the default experiment of an arm; with the file "
                              f"{args.robot} set {key} in it instead (or leave out {flag})")


def cmd_run(args: argparse.Namespace) -> int:
    _check_duration(args)
    config = with_engine(config_from_args(args), args.plant)
    out = args.out or config.output.get("dir") or f"results/{config.name}"
    return _run_and_report(config, args, out)


def cmd_reproduce(args: argparse.Namespace) -> int:
    import warnings

    from ocr.sim.posture import SingularStartWarning

    _check_duration(args)
    with warnings.catch_warnings():  # the paper's arm starts hanging straight down, by choice
        warnings.simplefilter("ignore", SingularStartWarning)
        return _run_and_report(with_engine(paper_config(), args.plant), args, args.out)


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _fitted_time_constants(config: ExperimentConfig, run) -> str:
    """The Gauss-Newton time constants the defaults lengthened for the arm (a controller whose
    table sets none), e.g. ``"pid+g+oc 73 ms"``; empty when none was."""
    from ocr.control.constants import TIME_CONSTANT

    parts = []
    for table in config.controllers:
        res = run.results.get(table["name"])
        if res is None or "time_constant" in table:
            continue
        value = res.meta.get("controller", {}).get("time_constant")
        if isinstance(value, float) and value > TIME_CONSTANT:
            parts.append(f"{table['name']} {1e3 * value:.0f} ms")
    return ", ".join(parts)


def _full_pd_controllers(config: ExperimentConfig, run) -> str:
    """The controllers whose default PD ``pd_shape = "auto"`` made the full matrix (a table that
    sets neither ``kp`` nor ``pd_shape``), e.g. ``"pid, pid+g+oc"``; empty when none."""
    names = []
    for table in config.controllers:
        res = run.results.get(table["name"])
        if res is None or "kp" in table or "pd_shape" in table:
            continue
        kp = res.meta.get("controller", {}).get("kp")
        if isinstance(kp, list) and kp and isinstance(kp[0], list):
            names.append(table["name"])
    return ", ".join(names)


def _run_and_report(config: ExperimentConfig, args: argparse.Namespace, out: str) -> int:
    from ocr.experiments.factory import describe_plant
    from ocr.experiments.outputs import check_output_file
    from ocr.experiments.report import comparison_table, detail_table
    from ocr.experiments.results import check_writable
    from ocr.experiments.runner import run_experiment, save_experiment
    from ocr.robots.joints import JointInfo
    from ocr.studies.metrics import joint_limit_margin

    check_writable(out, overwrite=args.overwrite)  # fail before a long run, not after
    if args.html:
        check_output_file(args.html, overwrite=args.overwrite, results_dir=out)
    run = run_experiment(config, duration=args.duration, progress=not args.quiet,
                         strict=args.strict or None, max_samples=args.max_samples)
    labels = run.labels
    what = (f"axes {labels}" if isinstance(labels, str) or run.task is None
            else f"{run.task.kind} task, axes {' '.join(labels)}")
    print(f"{config.name}: {run.robot.name}, {what}, frame {run.robot.frame}, "
          f"{run.results[next(iter(run.results))].t[-1]:.2f} s simulated")
    print(f"plant: {describe_plant(config.plant)}")
    if config.source.endswith("(generated)") and config.experiment.get("description"):
        print(f"path: {config.experiment['description']}")
    if config.source.endswith("(generated)") and config.experiment.get("start"):
        print(f"start: {config.experiment['start']}")
    fitted = _fitted_time_constants(config, run)
    if fitted:
        print(f"time constant: {fitted} (the PD's slowest mode at the start is slow; "
              "`time_constant` sets it: docs/method.md)")
    full = _full_pd_controllers(config, run)
    if full:
        print(f"PD: the full matrix K = ω² Λ(q0) for {full} (the diagonal default is "
              "unstable as sampled on this arm; `ocr inspect`, docs/method.md \"The PD's form\")")
    margins = {name: joint_limit_margin(res, run.robot).margin for name, res in run.results.items()
               if len(res.t)}
    joints = JointInfo.of(run.robot)
    print(comparison_table(run.summaries, labels, margins, joints))
    if args.detail:
        from ocr.studies.metrics import redundancy_metrics

        print()
        print(detail_table(run.summaries, labels, joints))
        rows = []
        for name, res in run.results.items():
            if len(res.t):
                m = redundancy_metrics(res, run.robot)
                rows.append([name, _fmt(m["null_self_motion"], ".3f"),
                             _fmt(m["limit_margin"], "+.3f"), m["limit_joint"] or "-",
                             _fmt(m["manipulability_min"], ".4f")])
        print()
        unit = joints.unit("position")
        print(format_table(["controller", f"self-motion [{unit}]", f"limit margin [{unit}]",
                            "closest joint", "min manipulability"], rows))
    path = save_experiment(run, out, overwrite=args.overwrite,
                           plots=not args.no_plots and config.output.get("plots", True))
    print(f"results written to {path}")
    if args.viz or args.html:
        from ocr.cli.viz_args import visualize_from_args

        name = list(run.results)[-1]
        visualize_from_args(args, run.robot, run.results[name])
    if run.interrupted:
        print("interrupted: the results hold what was computed", file=sys.stderr)
        return 130
    diverged = [n for n, r in run.results.items() if r.status == "diverged"]
    for name in diverged:
        print(f"{name}: {run.results[name].message}", file=sys.stderr)
    return 1 if diverged else 0
