"""Typed configuration keys: what a key holds, its unit, default and one-line doc.

One :class:`Key` record describes one key of an experiment file or one gain of a controller
type. The experiment schema (:mod:`ocr.experiments.schema`) and the controller registry
(:mod:`ocr.control.registry`) are tables of them; validation, the studies' dotted keys, the
command-line help and the key tables of docs/configuration.md are all derived from those tables.
"""

from __future__ import annotations

import difflib
import numbers
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

__all__ = ["BOOL", "GAIN", "INT", "KINDS", "LOCK", "NUMBER", "NUMBERS", "STR", "TABLE", "Key",
           "fits", "suggest"]

NUMBER = "a number"
NUMBERS = "a number or a list of numbers"
GAIN = "a number, a list of numbers or a matrix (a list of rows of numbers)"
INT = "a whole number"
BOOL = "true or false"
STR = "a string"
LOCK = "a table of joint = value, or a list of names"
TABLE = "a table"
KINDS = (NUMBER, NUMBERS, GAIN, INT, BOOL, STR, LOCK, TABLE)
"""The value kinds a key can hold, as the words error messages use."""


@dataclass(frozen=True)
class Key:
    """One configuration key.

    Attributes:
        name: The key as written in a file (``sample_time``).
        kind: One of :data:`KINDS`.
        unit: Unit of its value (``"s"``, ``"N m"``, ``""`` for none).
        default: The value used when the key is absent, or None when there is none (or when it
            depends on the arm: then ``default_text`` says how it is computed).
        doc: One line.
        default_text: How the default is found, for the docs (default: ``repr(default)``).
        choices: The allowed values of a string key, or empty.
    """

    name: str
    kind: str
    unit: str
    default: Any
    doc: str
    default_text: str = ""
    choices: tuple[str, ...] = ()

    def describe_default(self) -> str:
        """The default as the documentation shows it."""
        if self.default_text:
            return self.default_text
        if self.default is None:
            return "-"
        if isinstance(self.default, bool):
            return "true" if self.default else "false"
        if isinstance(self.default, str):
            return f'"{self.default}"'
        return f"{self.default:g}" if isinstance(self.default, float) else str(self.default)

    def check(self, value: Any) -> str | None:
        """Why ``value`` does not fit this key (``"must be a number"``), or None if it does."""
        if not fits(value, self.kind):
            return f"must be {self.kind}"
        if self.choices and value not in self.choices:
            return f"must be one of {', '.join(map(repr, self.choices))}"
        return None


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def fits(value: Any, kind: str) -> bool:
    """Whether a parsed TOML value is of a kind of :data:`KINDS`."""
    if kind == NUMBER:
        return _is_number(value)
    if kind == NUMBERS:
        return _is_number(value) or (isinstance(value, list) and bool(value)
                                     and all(_is_number(v) for v in value))
    if kind == GAIN:
        return fits(value, NUMBERS) or (isinstance(value, list) and bool(value) and all(
            isinstance(row, list) and bool(row) and all(_is_number(v) for v in row)
            for row in value))
    if kind == INT:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == BOOL:
        return isinstance(value, bool)
    if kind == STR:
        return isinstance(value, str)
    if kind == LOCK:
        return (isinstance(value, dict) and all(_is_number(v) for v in value.values())) or \
            (isinstance(value, list) and all(isinstance(v, str) for v in value))
    if kind == TABLE:
        return isinstance(value, dict)
    return True


def suggest(word: str, options: Iterable[str], what: str = "valid", *, n: int = 1,
            cutoff: float = 0.5, fallback: str | None = None) -> str:
    """The one "did you mean" of ocr: the closest options to ``word``, else what there is.

    Every message that suggests a name (keys, tables, controller types, trajectories, robots,
    studies) is built here.

    Args:
        word: What the user wrote.
        options: The valid names.
        what: Label of the list shown when nothing is close (``"valid: a, b, c"``).
        n: How many close names to offer at most.
        cutoff: Similarity threshold of :func:`difflib.get_close_matches` (0 to 1).
        fallback: Text shown instead of the list when nothing is close (e.g. where the list
            is long: ``"run `ocr robots` for the list"``).

    Returns:
        ``"did you mean 'x'?"`` (``"did you mean 'x', 'y'?"``), else ``fallback`` or
        ``"<what>: a, b, c"``.
    """
    options = sorted(options)
    close = difflib.get_close_matches(str(word), options, n=n, cutoff=cutoff)
    if close:
        return f"did you mean {', '.join(map(repr, close))}?"
    return fallback if fallback is not None else f"{what}: {', '.join(options)}"
