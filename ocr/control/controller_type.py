"""The record of one controller type (:class:`ControllerType`) and what every type shares: the
build context, the common keys, and the helpers that scale gains.

The registry of types is :mod:`ocr.control.registry`; the types themselves are defined in
:mod:`ocr.control.types_basic` and :mod:`ocr.control.types_optimal`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ocr.control.base import Controller
from ocr.control.constants import SAMPLE_TIME
from ocr.exceptions import ConfigError
from ocr.keys import STR, Key, suggest
from ocr.kinematics.tasks import Task
from ocr.robots.model import RobotModel

__all__ = ["COMMON_KEYS", "COMMON_NAMES", "BuildContext", "ControllerType", "bandwidth_scale",
           "plain", "times"]

Defaults = Callable[[RobotModel, np.ndarray, Mapping[str, Any], "Task | None", float],
                    dict[str, Any]]
"""``defaults(robot, q0, given, task, sample_time)``: the arm-scaled default of every key that
has one, at the start posture q0, for the task's axes (None: the robot's position task) and
the control period T_s [s]; ``given`` (the user's keys) lets a default depend on a choice (the
update rule decides whether the PID keeps an integral)."""


@dataclass(frozen=True)
class BuildContext:
    """What every controller is built with besides its gains.

    Attributes:
        sample_time: Control period T_s [s].
        torque_limit: Per-joint torque bound [N m] (scalar or (n,)), or None for the model's
            effort limits.
        model: The controller's own Pinocchio model, or None for the robot's.
        q0: The start posture, of shape (nq,), at which arm-scaled defaults are computed, or
            None for the robot's home.
        task: The task the controller tracks (:mod:`ocr.kinematics.tasks`), or None for the
            robot's position task.
        backend: ``"auto"``, ``"python"`` or ``"compiled"`` (:mod:`ocr.backend`).
    """

    sample_time: float = SAMPLE_TIME
    torque_limit: float | list[float] | None = None
    model: pin.Model | None = None
    q0: np.ndarray | None = None
    task: Task | None = None
    backend: str = "auto"


COMMON_KEYS = (
    Key("name", STR, "", None, "name in tables and results (default the type)"),
    Key("type", STR, "", "pid+oc", "the controller type (see `ocr controllers`)"),
)
COMMON_NAMES = tuple(k.name for k in COMMON_KEYS)


def plain(value: Any) -> Any:
    """Numbers and arrays as Python floats and lists (what a TOML file holds)."""
    if isinstance(value, np.ndarray):
        if value.ndim == 2:  # a gain matrix: a list of rows
            return [[float(v) for v in row] for row in value]
        return [float(v) for v in value.reshape(-1)]
    if isinstance(value, (np.floating, np.integer)):
        return float(value)
    return value


@dataclass(frozen=True)
class ControllerType:
    """One controller type.

    Attributes:
        name: Type name, as in ``type = "pid+oc"`` and ``--controller``.
        description: One line for ``ocr controllers`` and the docs.
        keys: Its gain and option keys (beyond ``name`` and ``type``).
        shared_tables: The experiment's shared gain tables merged into its table
            (``"pid"``, ``"optimal"``), the controller's own keys winning.
        defaults: Arm-scaled defaults at the start posture (see :data:`Defaults`).
        make: Builds the controller from a complete table: ``make(robot, table, context,
            name)``.
        scale: The type's main gains scaled by one factor s (the knob a tuning search turns):
            ``scale(table, s)`` → table, from a complete table.
    """

    name: str
    description: str
    keys: tuple[Key, ...]
    shared_tables: tuple[str, ...]
    defaults: Defaults
    make: Callable[[RobotModel, Mapping[str, Any], BuildContext, str], Controller]
    scale: Callable[[dict[str, Any], float], dict[str, Any]]

    @property
    def key_names(self) -> tuple[str, ...]:
        """Names of its keys."""
        return tuple(k.name for k in self.keys)

    def effective(self, robot: RobotModel, table: Mapping[str, Any],
                  q0: np.ndarray | None = None, task: Task | None = None,
                  sample_time: float = SAMPLE_TIME) -> dict[str, Any]:
        """The complete table a controller of this type runs with on ``robot``: ``table``'s
        gains over the arm's defaults at the start posture ``q0`` (default home) for ``task``
        (default the robot's position task) and the control period ``sample_time`` [s],
        numbers as plain floats (TOML-ready).

        Raises:
            ConfigError: ``table`` has a key this type does not take.
        """
        extra = [k for k in table if k not in self.key_names and k not in COMMON_NAMES]
        if extra:
            raise ConfigError(f"controller type {self.name!r} takes no key {extra[0]!r}; "
                              f"{suggest(extra[0], self.key_names, 'its keys')}")
        given = {k: v for k, v in table.items() if k not in COMMON_NAMES}
        start = robot.q_home if q0 is None else np.asarray(q0, dtype=float)
        defaults = self.defaults(robot, start, given, task, float(sample_time))
        out = {k: plain(v) for k, v in defaults.items()}
        out.update(given)
        return out

    def scaled(self, robot: RobotModel, table: Mapping[str, Any], s: float,
               q0: np.ndarray | None = None, task: Task | None = None,
               sample_time: float = SAMPLE_TIME) -> dict[str, Any]:
        """The complete table with the main gains scaled by ``s`` > 0 (see :attr:`scale`)."""
        if not (s > 0 and np.isfinite(s)):
            raise ConfigError(f"gain scale {s!r} must be a positive number")
        out = self.scale(self.effective(robot, table, q0, task, sample_time), float(s))
        return {k: plain(v) for k, v in out.items()}

    def build(self, robot: RobotModel, table: Mapping[str, Any],
              context: BuildContext | None = None) -> Controller:
        """A controller of this type from a (possibly partial) table of its keys, with defaults
        at the context's start posture.

        Raises:
            ConfigError: a key this type does not take. GainError: invalid gains.
        """
        context = context or BuildContext()
        name = str(table.get("name", self.name))
        return self.make(robot, self.effective(robot, table, context.q0, context.task,
                                               context.sample_time), context, name)


def times(table: dict[str, Any], factors: Mapping[str, float]) -> dict[str, Any]:
    """``table`` with each key of ``factors`` multiplied by its factor."""
    out = dict(table)
    for key, factor in factors.items():
        out[key] = (np.asarray(out[key], dtype=float) * factor).tolist()
    return out


def bandwidth_scale(kp: str, kd: str, *extra: str
                    ) -> Callable[[dict[str, Any], float], dict[str, Any]]:
    """Scaling by a bandwidth factor s: stiffness ``kp`` by s², damping ``kd`` (and ``extra``)
    by s."""
    return lambda t, s: times(t, {kp: s * s, kd: s, **dict.fromkeys(extra, s)})
