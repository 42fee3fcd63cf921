"""Ready-made experiments: the paper's (bundled), and a working default for any arm.

These take typed values (the command line parses its strings first) and return a validated
:class:`~ocr.experiments.config.ExperimentConfig`, as a configuration file would.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from importlib.resources import files
from typing import TYPE_CHECKING, Any

import numpy as np

from ocr.control.registry import CONTROLLERS
from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig, parse_config
from ocr.experiments.schema import default
from ocr.experiments.toml_writer import dumps_toml
from ocr.keys import suggest
from ocr.kinematics.tasks import Task
from ocr.robots import RobotModel, RobotRef
from ocr.sim.task_paths import TaskPath

if TYPE_CHECKING:
    from ocr.sim.route import Route

__all__ = ["FITTED", "KEY_SEGMENT", "ORIENTATION_TURN", "PRESET_SUBSTEPS", "TRAJECTORIES",
           "default_config", "default_start", "fit_circle", "fit_orientation_keys", "fit_path",
           "paper_config"]

PAPER_CONFIG = "configs/paper.toml"
TRAJECTORIES = ("circle", "figure8", "minjerk", "paper", "hold")
"""Trajectories of :func:`default_config`."""
FITTED = ("circle", "figure8", "minjerk")
"""Trajectories of :func:`default_config` fitted to the arm by :func:`fit_path`."""
PRESET_SUBSTEPS = 2
"""Plant RK4 steps per period of :func:`default_config` (lighter than the schema's default;
the written configuration records it)."""


def paper_config() -> ExperimentConfig:
    """The bundled configuration of the paper's experiment (Tables 2-4, trajectory (16))."""
    resource = files("ocr.experiments").joinpath(PAPER_CONFIG)
    return parse_config(resource.read_text(encoding="utf-8"), source="paper.toml")


def default_config(robot: RobotRef | str, *, controllers: Sequence[str] = ("pid", "pid+oc"),
                   trajectory: str = "circle", radius: float | None = None,
                   duration: float | None = None, sample_time: float | None = None,
                   torque_limit: float | None = None,
                   q0: Sequence[float] | None = None) -> ExperimentConfig:
    """An experiment on any arm: a path through its start position, fitted to the arm.

    The start is home, unless home is singular (:mod:`ocr.sim.posture`): it then moves to a
    well-conditioned posture nearby, written as ``q0`` into the ``[robot]`` table and said in
    ``[experiment] start``. A circle, figure 8 or min-jerk move of the default size is fitted
    inside the workspace and the joint limits by :func:`fit_path` (moved, then shrunk), and
    ``[experiment] description`` says what was chosen and why.

    Args:
        robot: The arm (a :class:`~ocr.robots.RobotRef`, or a built-in name or URDF path).
        controllers: Registered controller types, each run once under its type's name.
        trajectory: One of :data:`TRAJECTORIES`: a ``circle`` or ``figure8`` through the start
            position in the plane of the first and last task axes, a ``minjerk`` out-and-back
            along the first axis, the paper's path, or ``hold`` (stay put).
        radius: Circle radius / figure-8 size / min-jerk distance [m]; default 10 % of the
            estimated reach.
        duration: Simulated time [s]; default the schema's.
        sample_time: Control period [s]; default the schema's.
        torque_limit: Torque bound [N m]; default the URDF's effort limits.
        q0: Initial joint coordinates [rad], one per joint, kept as given; default home (moved
            when singular).

    Raises:
        ConfigError: unknown controller or trajectory, or no default path of the size fits
            the arm. OcrError: the robot does not load.
    """
    from ocr.experiments.runner import initial_configuration
    from ocr.kinematics import TaskKinematics
    from ocr.sim.reach import estimate_workspace
    from ocr.sim.task_setup import task_axes_text, task_of

    ref = robot if isinstance(robot, RobotRef) else RobotRef.create(robot)
    arm = ref.load()
    task = task_of(ref, arm) if ref.task_kind != "position" else None
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ConfigError(f"unknown controller {', '.join(bad) or '(none)'}; "
                          f"{suggest((bad or [''])[0], CONTROLLERS, 'choose among')}")
    if trajectory not in TRAJECTORIES:
        raise ConfigError(f"unknown trajectory {trajectory!r}; "
                          f"{suggest(trajectory, TRAJECTORIES, 'choose among')}")
    robot_table = ref.resolved(arm, None if task is None else task_axes_text(task)).to_table()
    if ref.lock is None:  # the built-in's locks stay implicit, as a user would write it
        robot_table.pop("lock", None)
    q_start, start_note = arm.q_home, None
    if q0 is not None:
        robot_table["q0"] = [float(v) for v in q0]
        q_start = initial_configuration(arm, robot_table)
    else:
        q_start, start_note = _fit_start(arm, robot_table)
    x_start = TaskKinematics(arm).position(q_start)
    size = radius or round(0.1 * estimate_workspace(arm).r_max, 4)
    duration = default("experiment.duration") if duration is None else duration
    path = _trajectory(trajectory, list(x_start), size, arm.m)
    description = f"{trajectory} through the start position"
    linear = task is None or any(u == "m" for u in task.units)
    if task is not None and not linear:  # an orientation task: key orientations, no position
        path, description = fit_orientation_keys(arm, task, float(duration), q_start)
    elif trajectory in FITTED and radius is None and (arm.m >= 2 or trajectory == "minjerk"):
        path, description = fit_path(arm, trajectory, x_start, size, float(duration), q_start,
                                     task=task)
    elif task is not None:
        path = {**path, "orientation": {"type": "hold"}}
    if task is not None and linear:
        description += ", holding the start orientation"
    control: dict = {"sample_time": default("control.sample_time") if sample_time is None
                     else sample_time}
    if torque_limit is not None:
        control["torque_limit"] = torque_limit
    data = {
        "experiment": {"name": arm.name, "description": description, "duration": duration,
                       **({"start": start_note} if start_note else {})},
        "robot": robot_table, "control": control,
        "controllers": [{"name": name, "type": name} for name in controllers],
        "trajectory": path, "plant": {"substeps": PRESET_SUBSTEPS},
    }
    return parse_config(dumps_toml(data), source=f"{arm.name} (generated)")


START_INSIDE = 0.25
"""Share of its range a joint at a limit of the default start is moved inside it."""


def default_start(arm: RobotModel) -> tuple[np.ndarray, str | None]:
    """The start posture of ``ocr run ARM`` without ``--q0`` (home, or the posture it moves to
    when home is singular, at a limit or too heavily loaded), and the one-line note of the
    move, or None."""
    return _fit_start(arm, {})


def _fit_start(arm: RobotModel, robot_table: dict) -> tuple[np.ndarray, str | None]:
    """The home posture, or a well-conditioned one near it inside the joint limits with their
    margin, carrying itself with at most half of each joint's effort if it can, when home is
    singular, at a limit, or needs more than ``GRAVITY_LOAD`` of an effort against gravity
    (written into ``robot_table["q0"]``); and the
    one-line note of the move, or None."""
    import pinocchio as pin

    from ocr.control.nullspace import bounded_joints
    from ocr.experiments.runner import initial_configuration
    from ocr.sim.feasibility import LIMIT_MARGIN
    from ocr.sim.posture import (
        GRAVITY_LOAD,
        describe_posture,
        gravity_load,
        start_conditioning,
        well_conditioned_start,
    )

    found = start_conditioning(arm, arm.q_home)
    iq, iv, lo, hi = bounded_joints(arm.model)
    q = arm.q_home[iq]
    close = (q < lo + LIMIT_MARGIN * (hi - lo)) | (q > hi - LIMIT_MARGIN * (hi - lo))
    load = gravity_load(arm, arm.q_home)
    if not found.singular and not close.any() and load <= GRAVITY_LOAD:
        return arm.q_home, None
    seed = arm.q_home.copy()  # joints at a limit start a quarter of their range inside it
    seed[iq] = np.where(close, np.clip(q, lo + START_INSIDE * (hi - lo),
                                       hi - START_INSIDE * (hi - lo)), q)
    moved = well_conditioned_start(arm, seed)
    if gravity_load(arm, moved) > GRAVITY_LOAD:  # none carries itself lightly: the best-conditioned
        moved = well_conditioned_start(arm, seed, max_load=np.inf)
    robot_table["q0"] = [round(float(v), 6) for v in
                         pin.difference(arm.model, pin.neutral(arm.model), moved)]
    q_start = initial_configuration(arm, robot_table)
    reasons = []
    if found.singular:
        reasons.append("singular" if found.kind == "singular" else f"singular: {found.kind}")
    if load > GRAVITY_LOAD:
        reasons.append(f"gravity needs {load:.0%} of a joint's effort")
    if close.any():
        names = [arm.model.names[int(j) + 1] for j in iv[close]]
        reasons.append(f"{', '.join(names[:3])}{' ...' if len(names) > 3 else ''} within "
                       f"{LIMIT_MARGIN:.0%} of a limit")
    after = start_conditioning(arm, q_start)
    if after.singular and after.ratio <= 1.05 * found.ratio and not close.any() \
            and load <= GRAVITY_LOAD:  # the arm is as poorly conditioned wherever it was tried
        del robot_table["q0"]
        return arm.q_home, (f"kept at {describe_posture(arm, arm.q_home)}: singular "
                            f"(σ_min/reach {found.ratio:.3f}), and no posture tried near it is "
                            "better conditioned")
    note = (f"moved from {describe_posture(arm, arm.q_home)} ({'; '.join(reasons)}) to "
            f"{describe_posture(arm, q_start)}")
    if after.singular:  # better, not good: say so
        note += (f", the best-conditioned posture found near it, still singular "
                 f"(σ_min/reach {after.ratio:.3f}, home {found.ratio:.3f})")
    return q_start, note


def fit_circle(robot: RobotModel, x_start: np.ndarray, radius: float, duration: float,
               q0: np.ndarray | None = None) -> tuple[dict, str]:
    """The default circle, fitted inside the arm's workspace and joint limits
    (:func:`fit_path` with ``kind="circle"``)."""
    return fit_path(robot, "circle", x_start, radius, duration,
                    robot.q_home if q0 is None else q0)


def _candidates(robot: RobotModel, kind: str, x_start: np.ndarray) -> list[np.ndarray]:
    """Directions of the path's offset from the start: in the plane of the first and last task
    axes for a circle (the historical one first, then towards the workspace's centre), along
    each task axis for a min-jerk move, none (the centre is the start) for a figure 8."""
    from ocr.sim.reach import estimate_workspace

    if kind == "figure8":
        return [np.zeros(2)]
    if kind == "minjerk":
        eye = np.eye(robot.m)
        return [sign * eye[i] for i in range(robot.m) for sign in (1.0, -1.0)]
    a, b = 0, robot.m - 1
    to_origin = np.asarray(estimate_workspace(robot).origin - x_start)[[a, b]]
    out = [np.array([-1.0, 0.0])]
    if np.linalg.norm(to_origin) > 1e-9:
        out.append(to_origin / np.linalg.norm(to_origin))
    return out + [np.array(d) for d in ((1.0, 0.0), (0.0, -1.0), (0.0, 1.0))]


def _table(robot: RobotModel, kind: str, x_start: np.ndarray, size: float,
           d: np.ndarray) -> dict:
    a, b = 0, robot.m - 1
    if kind == "minjerk":
        return {"type": "minjerk", "relative": True, "duration": 4.0,
                "waypoints": [[0.0] * robot.m, (size * d).tolist(), [0.0] * robot.m]}
    center = np.array(x_start, dtype=float)
    if kind == "figure8":
        return {"type": "figure8", "center": center.tolist(), "size": round(size, 6),
                "plane": [a, b], "omega": 1.0}
    center[[a, b]] += size * d
    table = {"type": "circle", "center": center.tolist(), "radius": round(size, 6),
             "plane": [a, b], "omega": 1.0}
    phase = float(np.arctan2(-d[1], -d[0]))
    if abs(phase) > 1e-12:
        table["phase"] = phase
    return table


def fit_path(robot: RobotModel, kind: str, x_start: np.ndarray, size: float, duration: float,
             q0: np.ndarray, task: Task | None = None) -> tuple[dict, str]:
    """A default path through the start position, fitted to the arm (docs/method.md).

    Each candidate must be followed by a bounded IK inside the joint limits (which also shows
    it in reach, whatever the sampled workspace estimate of :func:`~ocr.sim.reach.check_reachable`
    says) with every joint at least :data:`~ocr.sim.feasibility.LIMIT_MARGIN` of its range
    from either limit, missing it by at most :data:`~ocr.sim.feasibility.MISS_TOLERANCE`
    (:func:`~ocr.sim.feasibility.check_feasible`). The directions of :func:`_candidates` are
    tried in turn, then the same at half the size, down to a sixteenth.

    Args:
        robot: The arm and its task.
        kind: ``"circle"``, ``"figure8"`` or ``"minjerk"``.
        x_start: Start position on the task axes [m], of shape (m,).
        size: Radius / figure-8 half-width / min-jerk distance [m] to try first.
        duration: Length of the run [s].
        q0: Start posture, of shape (nq,).
        task: An orientation or pose task with linear axes (the robot's axes): the path is its
            position part, the start orientation held (``[trajectory.orientation] type =
            "hold"``), and the IK follows the whole pose (the task's weighed error).

    Returns:
        The ``[trajectory]`` table and a one-line description of what was chosen and why.

    Raises:
        ConfigError: no candidate down to a sixteenth of the size is feasible.
    """
    from ocr.sim.feasibility import LIMIT_MARGIN, MISS_TOLERANCE, check_feasible
    from ocr.sim.reach import check_reachable
    from ocr.sim.trajectory_spec import make_trajectory

    word = {"circle": "circle of radius", "figure8": "figure 8 of half-width",
            "minjerk": "min-jerk move out and back over"}[kind]
    candidates, reason = _candidates(robot, kind, x_start), None
    route = posture_route(robot, q0) if task is None else None
    first: dict[int, str | None] = {}  # why the first candidate of each size was refused
    for scale in (1, 2, 4, 8, 16):
        for i, d in enumerate(candidates):
            table = _table(robot, kind, x_start, size / scale, d)
            path = make_trajectory(table, robot.m, x_start)
            why = None
            if task is not None:
                table = {**table, "orientation": {"type": "hold"}}
                found = check_feasible(robot, _task_path(table, task, q0), duration, q0,
                                       margin=LIMIT_MARGIN, stop_above=MISS_TOLERANCE,
                                       task=task)
            else:
                found = check_feasible(robot, path, duration, q0, margin=LIMIT_MARGIN,
                                       stop_above=MISS_TOLERANCE)
            if not found.feasible:  # the IK followed it: in reach, whatever the estimate says
                why = (f"inside the joint limits of {found.joint}" if found.joint
                       else "in reach")
                if not found.joint and not check_reachable(robot, path, duration):
                    why = "inside the estimated workspace"
            elif route is not None:
                why = _route_reason(robot, path, duration, q0, route)
            elif task is None and passes_singular(robot, found.q):  # the only route there is
                why = "clear of singularities"
            reason = reason or why
            if i == 0:
                first[scale] = why
            if why is None:  # say why the first candidate of the size above (or this) failed
                said = first.get(scale // 2 if i == 0 else scale) or reason
                return table, _describe(robot, kind, word, size, scale, d, i, said)
    axes = f"{robot.axes[0]}{robot.axes[-1]}"
    raise ConfigError(f"{robot.name}: no default {kind} of size {size:.3g} m down to "
                      f"{size / 16:.2g} m through the start position stays {reason} (plane "
                      f"{axes}, {LIMIT_MARGIN:.0%} margin); give a smaller --radius, another "
                      "start posture with --q0, or a trajectory in a configuration file")


def posture_route(robot: RobotModel, q0: np.ndarray) -> Route | None:
    """The route ocr's null-space posture and barrier take on a redundant arm, held at q0 with
    the default gains (:mod:`ocr.sim.route`); None when the arm has no null space."""
    from ocr.control.defaults import default_nullspace_gains
    from ocr.sim.route import Route

    gains = default_nullspace_gains(robot, q0)
    if gains is None or not np.any(gains.stiffness > 0):
        return None
    return Route(np.asarray(q0, dtype=float).copy(), gains.stiffness / gains.stiffness.max(),
                 gains.limit_band)  # the barrier's default ratio (LIMIT_RATIO) to the posture


def _route_reason(robot: RobotModel, path: Callable[[float], Any], duration: float,
                  q0: np.ndarray, route: Route) -> str | None:
    """Why a path the bounded IK follows is still refused: the posture-holding route misses it,
    brings a joint within :data:`~ocr.sim.route.ROUTE_MARGIN` of a limit, or passes a posture
    less well conditioned than :data:`~ocr.sim.feasibility.SINGULAR_RATIO` (and than half of
    the start's); else None."""
    from ocr.control.nullspace import bounded_joints
    from ocr.sim.feasibility import MISS_TOLERANCE, check_feasible
    from ocr.sim.route import ROUTE_MARGIN, route_shortfall

    followed = check_feasible(robot, path, duration, q0, stop_above=MISS_TOLERANCE, route=route)
    if not followed.feasible:
        return "in reach of the route that holds the start posture"
    iq, iv, lo, hi = bounded_joints(robot.model)
    names = [robot.model.names[int(j) + 1] for j in iv]
    short = route_shortfall(followed.q, np.asarray(q0, dtype=float), iq, lo, hi, names)
    if short is not None:
        return (f"clear of {short[0]}'s limits ({ROUTE_MARGIN:.1%} of its range) on the route "
                "that holds the start posture")
    if passes_singular(robot, followed.q):
        return "clear of singularities on the route that holds the start posture"
    return None


def passes_singular(robot: RobotModel, q: np.ndarray) -> bool:
    """Whether a route (K, nq) passes a posture whose σ_min(J)/reach is below
    :data:`~ocr.sim.feasibility.SINGULAR_RATIO` and below half the start's (its first row)."""
    from ocr.sim.feasibility import SINGULAR_RATIO
    from ocr.sim.reach import estimate_workspace
    from ocr.sim.route import conditioning

    reach, data = estimate_workspace(robot).r_max, robot.model.createData()
    ratios = [conditioning(robot, data, qk, reach) for qk in q]
    return min(ratios) < min(SINGULAR_RATIO, 0.5 * ratios[0])


def _task_path(table: dict, task: Task, q0: np.ndarray) -> TaskPath:
    """The desired motion of a task from a ``[trajectory]`` table, from the start q0."""
    from ocr.sim.task_paths import make_task_trajectory

    task.measure(q0)
    return make_task_trajectory(table, task, task.data.oMf[task.frame_id].copy())


ORIENTATION_TURN = 0.2
"""Largest turn [rad] of the default key orientations of an orientation task (about 11°)."""
KEY_SEGMENT = 2.0
"""Time [s] from one default key orientation to the next (minimum jerk)."""


def fit_orientation_keys(robot: RobotModel, task: Task, duration: float, q0: np.ndarray
                         ) -> tuple[dict, str]:
    """The default path of an orientation task: from the start orientation, a turn of
    :data:`ORIENTATION_TURN` about each of its world axes in turn and back (key orientations,
    minimum-jerk geodesics, :data:`KEY_SEGMENT` apart), fitted to the arm by the bounded IK
    of the task (halved until it is followed inside the joint limits with their margin).

    Raises:
        ConfigError: no turn down to an eighth is feasible.
    """
    from ocr.sim.feasibility import LIMIT_MARGIN, MISS_TOLERANCE, check_feasible

    axes = [("xyz".index(label[1])) for label in task.labels]
    for scale in (1, 2, 4, 8):
        turn = ORIENTATION_TURN / scale
        turns = [[0.0, 0.0, 0.0]] + [(turn * np.eye(3)[i]).tolist() for i in axes] + \
            [[0.0, 0.0, 0.0]]
        table = {"orientation": {"type": "keys", "turns": turns,
                                 "duration": KEY_SEGMENT * (len(turns) - 1), "hold": 0.0}}
        found = check_feasible(robot, _task_path(table, task, q0), duration, q0,
                               margin=LIMIT_MARGIN, stop_above=MISS_TOLERANCE, task=task)
        if found.feasible:
            return table, (f"key orientations: turns of {turn:.3g} rad about "
                           f"{', '.join(task.labels)} in turn from the start orientation")
    raise ConfigError(f"no default orientation path down to {ORIENTATION_TURN / 8:.3g} rad "
                      "stays inside the joint limits; give [trajectory.orientation] in a file")


def _describe(robot: RobotModel, kind: str, word: str, size: float, scale: int, d: np.ndarray,
              index: int, reason: str | None) -> str:
    text = f"{word} {size / scale:.4g} m through the start position"
    if kind == "minjerk":
        axis = robot.axes[int(np.argmax(np.abs(d)))]
        text = f"{word} {size / scale:.4g} m along {'+' if d.max() > 0 else '-'}{axis}"
    if index and kind == "circle":
        text += (f", centred {size / scale:.3g} m along ({d[0]:+.2f}, {d[1]:+.2f}) of axes "
                 f"{robot.axes[0]}{robot.axes[-1]}")
    if scale > 1:
        text += f", shrunk from {size:.4g} m"
    if index or scale > 1:
        text += f" to stay {reason}"
    return text


def _trajectory(kind: str, x_start: list[float], size: float, m: int) -> dict:
    plane = [0, m - 1]
    if kind in ("circle", "figure8") and m >= 2:
        center = list(x_start)
        center[plane[0]] -= size if kind == "circle" else 0.0
        key = "radius" if kind == "circle" else "size"
        return {"type": kind, "center": center, key: size, "plane": plane, "omega": 1.0}
    if kind == "paper":
        return {"type": "paper"}
    if kind == "hold":
        return {"type": "constant"}
    offset = [size] + [0.0] * (m - 1)
    return {"type": "minjerk", "relative": True, "duration": 4.0,
            "waypoints": [[0.0] * m, offset, [0.0] * m]}
