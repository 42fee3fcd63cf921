"""Value types of the experiment configuration: a number where a number is due, and so on.

Checked at parse time, so that ``sample_time = "fast"`` is a one-line error naming the key, not
a traceback from deep inside a controller.
"""

from __future__ import annotations

import numbers
from typing import Any

from ocr.exceptions import ConfigError

__all__ = ["TYPES", "check_table", "check_types"]

NUMBER, NUMBERS, INT, BOOL, STR, LOCK = "a number", "a number or a list of numbers", \
    "a whole number", "true or false", "a string", "a table of joint = value, or a list of names"

_GAINS = {k: NUMBERS for k in ("kp", "kd", "ki", "integral_limit", "joint_damping", "k_o",
                               "alpha", "gamma", "ik_gain", "damping", "joint_kp", "joint_kd",
                               "null_gain", "null_kp", "null_kd", "regularization")}
_GAINS |= {"gamma_units": STR, "sensitivity": STR, "scheme": STR, "substeps": INT,
           "clamp_tau_o": BOOL, "name": STR, "type": STR}
TYPES: dict[str, dict[str, str]] = {
    "experiment": {"name": STR, "description": STR, "duration": NUMBER},
    "robot": {"name": STR, "path": STR, "frame": STR, "axes": STR, "lock": LOCK,
              "q0": NUMBERS, "q0_deg": NUMBERS, "gravity": NUMBERS},
    "control": {"sample_time": NUMBER, "torque_limit": NUMBERS},
    "pid": _GAINS, "optimal": _GAINS,
    "plant": {"substeps": INT, "seed": INT, "strict": BOOL},
    "plant.mismatch": {"mass": NUMBER, "inertia": NUMBER, "com": NUMBER, "seed": INT,
                       "distribution": STR},
    "plant.friction": {"viscous": NUMBERS, "coulomb": NUMBERS, "v_eps": NUMBER},
    "plant.encoder": {"counts_per_rev": NUMBER, "position_noise": NUMBER,
                      "velocity_noise": NUMBER, "velocity_from_positions": BOOL},
    "plant.joint_limits": {"stiffness": NUMBER, "damping": NUMBER},
    "output": {"dir": STR, "plots": BOOL},
}


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _fits(value: Any, kind: str) -> bool:
    if kind == NUMBER:
        return _is_number(value)
    if kind == NUMBERS:
        return _is_number(value) or (isinstance(value, list) and bool(value)
                                     and all(_is_number(v) for v in value))
    if kind == INT:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == BOOL:
        return isinstance(value, bool)
    if kind == STR:
        return isinstance(value, str)
    if kind == LOCK:
        return (isinstance(value, dict) and all(_is_number(v) for v in value.values())) or \
            (isinstance(value, list) and all(isinstance(v, str) for v in value))
    return True


def check_table(table: dict, where: str, source: str, types: dict[str, str]) -> None:
    """Raise ConfigError for the first key of ``table`` whose value is not of its type."""
    for key, value in table.items():
        kind = types.get(key)
        if kind is not None and not _fits(value, kind):
            raise ConfigError(f"{source}: [{where}] {key} = {value!r} must be {kind}")


def check_types(data: dict, source: str) -> None:
    """Check the value types of a parsed experiment document (keys are checked elsewhere)."""
    for where, types in TYPES.items():
        table: Any = data
        for part in where.split("."):
            table = table.get(part, {}) if isinstance(table, dict) else {}
        if isinstance(table, dict):
            check_table(table, where, source, types)
    for i, ctrl in enumerate(data.get("controllers") or []):
        if isinstance(ctrl, dict):
            check_table(ctrl, f"controllers #{i + 1}", source, _GAINS)
