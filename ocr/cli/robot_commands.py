"""``ocr robots``, ``ocr inspect`` and ``ocr verify``: what arms there are and whether ocr's
analytical derivatives hold on them."""

from __future__ import annotations

import argparse

import numpy as np

from ocr.backend import describe
from ocr.cli.common import (
    add_robot_arguments,
    parse_floats,
    positive_int,
    robot_from_args,
    robot_ref_from_args,
)
from ocr.robots import ROBOTS
from ocr.robots.joints import JOINT_UNITS, joint_kinds
from ocr.tables import format_table

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the robot subcommands."""
    p = sub.add_parser("robots", help="list the built-in robots")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("inspect", help="joints, limits, frames and masses of an arm")
    add_robot_arguments(p)
    p.set_defaults(func=cmd_inspect)

    p = sub.add_parser("verify", help="check a URDF and every analytical derivative against "
                       "finite differences (run this first on your own arm)",
                       description="ROBOT may also be an experiment file (.toml): its robot, "
                       "start posture and PID gains are checked.")
    add_robot_arguments(p)
    p.add_argument("--q0", metavar="Q1,Q2,...", help="start posture of the closed-loop check "
                   "[rad, or m for a prismatic joint], comma- or space-separated, e.g. --q0 "
                   "-0.1,0.2 (default home)")
    p.add_argument("--task", metavar="TASK", help="also check a task's derivatives (e, ė, J, "
                   "N, H, b) against finite differences on the manifold: orientation or pose "
                   "(with --axes among x y z rx ry rz); the closed-loop rows stay on the "
                   "position task")
    p.add_argument("--samples", type=positive_int, default=5,
                   help="random states per check (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-closed-loop", action="store_true",
                   help="skip the closed-loop sensitivity check (the slow one)")
    p.add_argument("--scheme", metavar="SCHEME", help="also check a cheaper sensitivity scheme "
                   "(heun, rk4-frozen, euler) against its own definition, and how closely it "
                   "approximates the RK4 loop (default: an experiment file's first optimal "
                   "controller's [optimal] scheme when it is one of those)")
    p.set_defaults(func=cmd_verify)


def cmd_robots(args: argparse.Namespace) -> int:
    rows = [(s.name, str(s.dof), s.frame, s.axes, s.source, s.description)
            for s in ROBOTS.values()]
    rows.append(("planar-N", "N", "tip", "xz", "generated",
                 "N uniform links of the paper arm's length and mass, e.g. planar-7"))
    rows.append(("random-SEED", "3-8", "tool", "xyz", "random",
                 "random serial arm drawn from SEED (0-999999), home bent, e.g. random-17"))
    rows.append(("random-SEED-zero", "3-8", "tool", "xyz", "random",
                 "the same arm with home q = 0 (stretched and singular on straight arms)"))
    print(format_table(("name", "dof", "frame", "axes", "source", "description"), rows))
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    model = robot.model
    default = robot.frame if args.frame is None else default_frame_of(args)
    print(f"robot {robot.name}: nq = {robot.nq}, nv = {robot.nv}, "
          f"frame {robot.frame!r} (default {default!r}), task axes {robot.axes!r}, "
          f"locked: {', '.join(robot.locked) or 'none'}")
    print(f"source: {robot.urdf_path}")
    rows = []
    for j in range(1, model.njoints):
        iq, iv = model.idx_qs[j], model.idx_vs[j]
        joint = model.joints[j]
        bounded = joint.nq == joint.nv
        units = JOINT_UNITS[joint_kinds(model)[iv]]
        rows.append((
            model.names[j], joint.shortname().replace("JointModel", ""),
            f"{model.lowerPositionLimit[iq]:.3f}" if bounded else "-",
            f"{model.upperPositionLimit[iq]:.3f}" if bounded else "-", units["position"],
            f"{robot.effort_limit[iv]:g} {units['torque']}",
            f"{model.velocityLimit[iv]:g} {units['velocity']}",
            f"{model.inertias[j].mass:.4g}",
        ))
    print(format_table(("joint", "type", "lower", "upper", "unit", "effort", "velocity",
                        "body mass [kg]"), rows))
    frames = [f.name for f in model.frames if f.name != "universe"]
    print(f"frames ({len(frames)}): {', '.join(frames)}")
    print(_pd_modes_line(robot))
    print(describe())
    return 0


def _pd_modes_line(robot) -> str:
    """The default Cartesian PD's slowest task mode at home and the time constant it sets."""
    from ocr.control.defaults import default_time_constant
    from ocr.control.loop_modes import loop_modes
    from ocr.control.types_basic import pid_defaults

    q = robot.q_home
    try:
        gains = pid_defaults(robot, q, integral=False)
        modes = loop_modes(robot, gains["kp"], gains["kd"], q, gains["joint_damping"])
        tc = default_time_constant(robot, gains["kp"], gains["kd"], q)
    except (np.linalg.LinAlgError, ValueError) as exc:  # a mass matrix that is not invertible
        return f"default PD at home: not computed ({exc})"
    if modes.decay == 0.0:
        return (f"default PD at home: singular (no decay); Gauss-Newton time constant "
                f"{1e3 * tc:.0f} ms")
    text = (f"default PD at home: slowest mode {modes.frequency:.3g} rad/s, decays at "
            f"{modes.decay:.3g}/s; Gauss-Newton time constant {1e3 * tc:.0f} ms; "
            f"{_sampled_text(robot, gains, q)}")
    if np.ndim(gains["kp"]) == 2:  # pd_shape auto chose the full matrix
        diagonal = pid_defaults(robot, q, integral=False, shape="diagonal")
        text += (f"; full-matrix K from Λ, as the diagonal one is "
                 f"{_sampled_text(robot, diagonal, q)}")
    return text


def _sampled_text(robot, gains: dict, q: np.ndarray) -> str:
    """Whether the default PD is stable as sampled at the default sample time."""
    from ocr.control.loop_modes import SAMPLED_TOLERANCE, sampled_radius, stable_sample_time
    from ocr.experiments.schema import default

    ts = float(default("control.sample_time"))
    args = (robot, gains["kp"], gains["kd"], ts, q, gains["joint_damping"])
    rho = sampled_radius(*args)
    if rho <= 1 + SAMPLED_TOLERANCE:
        return f"stable as sampled at {1e3 * ts:g} ms"
    return (f"UNSTABLE as sampled at {1e3 * ts:g} ms (x{rho:.3g} per period; stable from "
            f"{1e3 * stable_sample_time(*args):.2g} ms)")


def _say_softening(robot, pid, q0, task) -> None:
    """One line when the closed-loop check softens a PD that is unstable as sampled."""
    from ocr.checks.closed_loop import sampled_softening
    from ocr.control.constants import SAMPLE_TIME
    from ocr.control.defaults import default_pid_gains

    q = robot.q_home if q0 is None else q0
    gains = pid or default_pid_gains(robot, q=q, task=task)
    _, halvings = sampled_softening(robot, gains, q, task, SAMPLE_TIME)
    if halvings:
        print(f"closed-loop check: the PD is unstable as sampled at {1e3 * SAMPLE_TIME:g} ms "
              f"here; its bandwidth "
              f"is halved {halvings}x for the check (a derivative check, not tuning: "
              "`ocr inspect` gives the stable sample time)")


def default_frame_of(args: argparse.Namespace) -> str:
    """The frame the robot would use without ``--frame``."""
    return robot_from_args(argparse.Namespace(**{**vars(args), "frame": None})).frame


def _verify_subject(args: argparse.Namespace):
    """(robot, start posture or None, PID gains or None, sensitivity scheme or None) from the
    arguments: a robot with ``--q0``, or an experiment file (its robot, q0, first controller's
    PID gains, first optimal controller's scheme)."""
    from ocr.experiments.runner import build_robot, initial_configuration

    if args.robot.endswith(".toml"):
        from ocr.control.registry import controller_type
        from ocr.control.types_basic import pid_gains
        from ocr.experiments.config import load_config
        from ocr.experiments.schema import default

        config = load_config(args.robot)
        robot = build_robot(config)
        q0 = initial_configuration(robot, config.robot)
        pid, scheme = None, None
        ts = float(config.control.get("sample_time", default("control.sample_time")))
        for spec in config.controllers:
            ctype = controller_type(spec["type"])
            if pid is None and "kp" in ctype.key_names and ctype.shared_tables:
                pid = pid_gains(robot, ctype.effective(robot, spec, q0, sample_time=ts))
            if scheme is None and "scheme" in ctype.key_names:
                scheme = ctype.effective(robot, spec, q0, sample_time=ts).get("scheme")
        return robot, q0, pid, scheme
    robot = robot_from_args(args)
    if not args.q0:
        return robot, None, None, None
    q0 = initial_configuration(robot, {"q0": parse_floats(args.q0, "--q0", robot.nv)})
    return robot, q0, None, None


def cmd_verify(args: argparse.Namespace) -> int:
    from ocr.checks import (
        crosscheck_forward_kinematics,
        mujoco_available,
        verify_closed_loop,
        verify_engines,
        verify_kinematics,
    )
    from ocr.checks.schemes import verify_scheme
    from ocr.control.schemes import LOW_ORDER
    from ocr.exceptions import ConfigError

    robot, q0, pid, scheme = _verify_subject(args)  # loading runs the URDF sanity checks
    scheme = getattr(args, "scheme", None) or scheme
    if scheme is not None and scheme not in LOW_ORDER and scheme != "rk4":
        raise ConfigError(f"--scheme {scheme!r} is not one of {', '.join(LOW_ORDER)}; the "
                          "default rk4 is what the closed-loop rows check")
    print(f"{robot.name}: URDF sane; nq = {robot.nq}, nv = {robot.nv}, frame {robot.frame!r}, "
          f"axes {robot.axes!r}; central finite differences at {args.samples} random states")
    if q0 is None and not args.no_closed_loop:
        # The closed-loop check starts where `ocr run` would: a home at a limit or a
        # singularity is not where the controllers run, and it makes the check non-smooth.
        from ocr.experiments.presets import default_start

        q0, note = default_start(robot)
        if note is not None:
            print(f"closed-loop check from the start of `ocr run`: {note}")
    checks = verify_kinematics(robot, samples=args.samples, seed=args.seed)
    kind = getattr(args, "task", None)
    task = None
    if kind and kind.strip().lower() != "position" and not args.robot.endswith(".toml"):
        from ocr.checks.task_derivatives import verify_task
        from ocr.sim.task_setup import task_of

        task = task_of(robot_ref_from_args(args), robot)
        print(f"task: {task.kind}, axes {' '.join(task.labels)}")
        checks += verify_task(task, robot, samples=args.samples, seed=args.seed)
    second = crosscheck_forward_kinematics(robot, samples=args.samples, seed=args.seed)
    if second is not None:
        checks.append(second)
    if not args.no_closed_loop:
        _say_softening(robot, pid, q0, task)
        checks += verify_closed_loop(robot, seed=args.seed, q0=q0, pid=pid, task=task)
    if scheme in LOW_ORDER:  # against its own definition, and what it approximates
        checks += verify_scheme(robot, scheme, samples=args.samples, seed=args.seed, q0=q0,
                                closed_loop=not args.no_closed_loop)
    if mujoco_available():  # the optional second engine: M, bias and forward dynamics
        checks += verify_engines(robot, seed=args.seed)
    rows = [(c.quantity, f"{c.abs_error:.2e}", f"{c.rel_error:.2e}", f"{c.tolerance:.0e}",
             "ok" if c.ok else "FAIL") for c in checks]
    print(format_table(("quantity", "max abs error", "max rel error", "tolerance", ""), rows))
    failed = [c.quantity for c in checks if not c.ok]
    if failed:
        print(f"FAILED: {', '.join(failed)}")
        for hint in _verify_hints(failed):
            print(f"try: {hint}")
        return 1
    print("all checks passed")
    return 0


def _verify_hints(failed: list[str]) -> list[str]:
    """What to try next for each kind of failed ``ocr verify`` row, once each."""
    hints = []
    if any("diverged" in q for q in failed):
        hints.append("the short check run diverged even with softened PID gains: check the "
                     "URDF's masses and effort limits (`ocr inspect`), start elsewhere "
                     "(--q0), or verify an experiment file with your gains")
    if any(q.startswith("closed-loop") and "diverged" not in q for q in failed):
        hints.append("the sensitivities disagree with the simulated loop: a joint saturating "
                     "or at its limit during the check makes it non-smooth; try another "
                     "posture (--q0) or a file with lower gains, and report it if it persists")
    if any("approximates the RK4 loop" in q for q in failed):
        hints.append("the cheaper sensitivity scheme is further than 1e-2 from the RK4 loop's "
                     "sensitivities on this arm: use the default scheme (rk4), or a Heun "
                     "scheme with more substeps")
    if any(q.startswith("scheme ") and "one period" in q for q in failed):
        hints.append("a sensitivity scheme disagrees with its own definition: report the arm "
                     "(this should not happen)")
    if any("yourdfpy" in q for q in failed):
        hints.append("two URDF parsers place the frame differently: look for joints they "
                     "read differently (mimic, floating or planar joints, duplicate names)")
    if any(q.startswith(("J ", "N ", "d(", "dg/dq")) for q in failed):
        hints.append("an analytical derivative disagrees with finite differences: check the "
                     "URDF with `ocr inspect` and report the arm (this should not happen)")
    if any(q.startswith("MuJoCo") for q in failed):
        hints.append("MuJoCo builds a different model from the URDF: see docs/plants.md for "
                     "what it converts (armature, joint limits, inertias)")
    return hints
