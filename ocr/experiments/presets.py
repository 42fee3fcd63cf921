"""Ready-made experiments: the paper's (bundled), and a working default for any arm.

These take typed values (the command line parses its strings first) and return a validated
:class:`~ocr.experiments.config.ExperimentConfig`, as a configuration file would.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib.resources import files

import numpy as np

from ocr.control.registry import CONTROLLERS
from ocr.exceptions import ConfigError
from ocr.experiments.config import ExperimentConfig, parse_config
from ocr.experiments.schema import default
from ocr.experiments.toml_writer import dumps_toml
from ocr.keys import suggest
from ocr.robots import RobotModel, RobotRef

__all__ = ["PRESET_SUBSTEPS", "TRAJECTORIES", "default_config", "paper_config"]

PAPER_CONFIG = "configs/paper.toml"
TRAJECTORIES = ("circle", "figure8", "minjerk", "paper", "hold")
"""Trajectories of :func:`default_config`."""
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
    """An experiment on any arm: a path through its start position, sized to its reach.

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
        q0: Initial joint coordinates [rad], one per joint; default home.

    Raises:
        ConfigError: unknown controller or trajectory. OcrError: the robot does not load.
    """
    from ocr.experiments.runner import initial_configuration
    from ocr.kinematics import TaskKinematics
    from ocr.sim.reach import estimate_workspace

    ref = robot if isinstance(robot, RobotRef) else RobotRef.create(robot)
    arm = ref.load()
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ConfigError(f"unknown controller {', '.join(bad) or '(none)'}; "
                          f"{suggest((bad or [''])[0], CONTROLLERS, 'choose among')}")
    if trajectory not in TRAJECTORIES:
        raise ConfigError(f"unknown trajectory {trajectory!r}; "
                          f"{suggest(trajectory, TRAJECTORIES, 'choose among')}")
    robot_table = ref.resolved(arm).to_table()
    if ref.lock is None:  # the built-in's locks stay implicit, as a user would write it
        robot_table.pop("lock", None)
    q_start = arm.q_home
    if q0 is not None:
        robot_table["q0"] = [float(v) for v in q0]
        q_start = initial_configuration(arm, robot_table)
    x_start = TaskKinematics(arm).position(q_start)
    size = radius or round(0.1 * estimate_workspace(arm).r_max, 4)
    duration = default("experiment.duration") if duration is None else duration
    path = _trajectory(trajectory, list(x_start), size, arm.m)
    description = f"{trajectory} through the start position"
    if trajectory == "circle" and arm.m >= 2 and radius is None:
        path, description = fit_circle(arm, x_start, size, float(duration))
    control: dict = {"sample_time": default("control.sample_time") if sample_time is None
                     else sample_time}
    if torque_limit is not None:
        control["torque_limit"] = torque_limit
    data = {
        "experiment": {"name": arm.name, "description": description, "duration": duration},
        "robot": robot_table, "control": control,
        "controllers": [{"name": name, "type": name} for name in controllers],
        "trajectory": path, "plant": {"substeps": PRESET_SUBSTEPS},
    }
    return parse_config(dumps_toml(data), source=f"{arm.name} (generated)")


def fit_circle(robot: RobotModel, x_start: np.ndarray, radius: float, duration: float
               ) -> tuple[dict, str]:
    """The default circle, fitted inside the arm's estimated workspace.

    The circle passes through the start position in the plane of the first and last task
    axes. Its centre is tried first at ``-radius`` along the first axis (the historical
    default), then towards the workspace's centre, then along the other plane directions; if
    no direction keeps the whole circle reachable, the radius is halved (three times at most)
    and the first circle found is kept with its warning.

    Returns:
        The ``[trajectory]`` table and a one-line description of what was chosen.
    """
    from ocr.sim.reach import check_reachable, estimate_workspace
    from ocr.sim.trajectory_spec import make_trajectory

    a, b = 0, robot.m - 1
    to_origin = np.asarray(estimate_workspace(robot).origin - x_start)[[a, b]]
    candidates = [np.array([-1.0, 0.0])]
    if np.linalg.norm(to_origin) > 1e-9:
        candidates.append(to_origin / np.linalg.norm(to_origin))
    candidates += [np.array(d) for d in ((1.0, 0.0), (0.0, -1.0), (0.0, 1.0))]
    first = None
    for size in (radius, radius / 2, radius / 4, radius / 8):
        for d in candidates:
            center = np.array(x_start, dtype=float)
            center[[a, b]] += size * d
            table = {"type": "circle", "center": center.tolist(), "radius": round(size, 6),
                     "plane": [a, b], "omega": 1.0}
            phase = float(np.arctan2(-d[1], -d[0]))
            if abs(phase) > 1e-12:
                table["phase"] = phase
            first = first or table
            if not check_reachable(robot, make_trajectory(table, robot.m, x_start), duration):
                where = "" if (d == candidates[0]).all() else \
                    f", centred {size:.3g} m along ({d[0]:+.2f}, {d[1]:+.2f}) of axes " \
                    f"{robot.axes[a]}{robot.axes[b]} to stay in reach"
                return table, (f"circle of radius {size:.4g} m through the start position"
                               f"{where}")
    return first, (f"circle of radius {radius:.4g} m through the start position (no circle "
                   "of this size stays inside the estimated workspace)")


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
