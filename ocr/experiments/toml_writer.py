"""TOML text from nested dictionaries (the inverse of ``tomllib.loads``), for writing
experiment and run configurations."""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ocr.exceptions import ConfigError

__all__ = ["dumps_toml", "toml_value"]


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def _toml_string(text: str) -> str:
    """A TOML basic string: raw UTF-8 (emoji and other astral characters included), with the
    quote, the backslash and control characters escaped as TOML allows (``\\uXXXX``)."""
    out = []
    for ch in text:
        code = ord(ch)
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            raise ConfigError(f"cannot write the text {text[:40]!r} to TOML: it holds a lone "
                              "surrogate (not a Unicode character)")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_string(key)


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (int, float)):
        return repr(value) if not isinstance(value, float) else repr(float(value))
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


def dumps_toml(data: dict) -> str:
    """TOML text of nested tables (``tomllib.loads`` gives ``data`` back); arrays of tables
    (lists of dicts) become ``[[...]]`` sections, deeper tables inside them inline tables."""
    lines: list[str] = []

    def is_aot(v: Any) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    def emit(path: list[str], table: dict, header: str | None) -> None:
        plain = [(k, v) for k, v in table.items() if not isinstance(v, dict) and not is_aot(v)]
        if header is not None:
            lines.append(header)
        lines.extend(f"{_toml_key(k)} = {toml_value(v)}" for k, v in plain)
        for k, v in table.items():
            sub = [*path, _toml_key(k)]
            if isinstance(v, dict):
                emit(sub, v, "[" + ".".join(sub) + "]")
            elif is_aot(v):
                for item in v:
                    lines.append("[[" + ".".join(sub) + "]]")
                    lines.extend(f"{_toml_key(a)} = {toml_value(b)}" for a, b in item.items())

    emit([], data, None)
    return "\n".join(lines) + "\n"
