"""The controller types of ocr, one record each: name, description, gain keys, defaults, builder.

Everything that needs to know which controllers exist reads :data:`CONTROLLERS`: configuration
validation, the experiment runner, ``ocr run --controller`` and ``ocr controllers``, the studies
and the documentation. Adding a controller type is adding one
:class:`~ocr.control.controller_type.ControllerType` to :mod:`ocr.control.types_basic` or
:mod:`ocr.control.types_optimal`.

A controller is built from a table of its gain keys (as in a ``[[controllers]]`` table of an
experiment file). Keys the table leaves out take the type's defaults for the arm at its start
posture (:mod:`ocr.control.defaults`), and :meth:`ControllerType.effective` gives the complete
table that was used, so a results folder records exactly what ran.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ocr.control.base import Controller
from ocr.control.controller_type import COMMON_KEYS, COMMON_NAMES, BuildContext, ControllerType
from ocr.control.types_basic import BASIC_TYPES
from ocr.control.types_optimal import OPTIMAL_TYPES
from ocr.exceptions import ConfigError
from ocr.keys import suggest
from ocr.robots.model import RobotModel

__all__ = ["COMMON_KEYS", "COMMON_NAMES", "CONTROLLERS", "BuildContext", "ControllerType",
           "build_controller", "controller_type"]

_ORDER = ("pid", "pid+g", "pid+oc", "pid+g+oc", "ik+pd", "osc")
CONTROLLERS: dict[str, ControllerType] = {
    t.name: t for t in sorted(BASIC_TYPES + OPTIMAL_TYPES, key=lambda t: _ORDER.index(t.name))}
"""Every controller type, by name, in the order tables list them."""


def controller_type(name: str) -> ControllerType:
    """The registered type called ``name``.

    Raises:
        ConfigError: no such type (the closest name is suggested).
    """
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown controller type {name!r}; "
                          f"{suggest(str(name), CONTROLLERS, 'choose one of')}") from None


def build_controller(robot: RobotModel, table: Mapping[str, Any],
                     context: BuildContext | None = None) -> Controller:
    """A controller from a ``[[controllers]]``-style table (``type``, optional ``name``, gains).

    Raises:
        ConfigError: unknown type or key. GainError: invalid gains.
    """
    return controller_type(table.get("type", "pid+oc")).build(robot, table, context)
