"""Axis selections of tasks: ``x y z`` (world translation) and ``rx ry rz`` (world rotation).

Text forms: ``"xyz"``, ``"xz ry"``, ``"x,y,z,rx,ry,rz"``, ``"xyzrz"`` (tokens ``r?[xyz]``; spaces,
commas and ``+`` separate). The selection is returned in canonical order.
"""

from __future__ import annotations

import re

import numpy as np

from ocr.exceptions import AxesError

__all__ = ["LINEAR_LABELS", "ROTATION_LABELS", "split_axes"]

LINEAR_LABELS = ("x", "y", "z")
ROTATION_LABELS = ("rx", "ry", "rz")
_TOKEN = re.compile(r"r?[xyz]")


def split_axes(text: str, nv: int, *, rotation_only: bool = False
               ) -> tuple[np.ndarray, np.ndarray]:
    """Indices (0, 1, 2 for x, y, z) of the linear and of the rotational axes in ``text``.

    Args:
        text: The selection (see the module docstring).
        nv: Number of joints: more axes than joints cannot be tracked.
        rotation_only: Plain letters name rotational axes (an orientation task's ``"xy"``).

    Raises:
        AxesError: unknown or repeated tokens, nothing selected, or more axes than joints.
    """
    body = re.sub(r"[\s,+]", "", str(text).lower())
    tokens = _TOKEN.findall(body)
    if not body or "".join(tokens) != body or len(set(tokens)) != len(tokens):
        raise AxesError(f"task axes {text!r} are not distinct tokens of x, y, z, rx, ry, rz; "
                        "give e.g. 'xyz', 'xz ry' or 'x y z rx ry rz'")
    if rotation_only:
        tokens = [t if t.startswith("r") else "r" + t for t in tokens]
        if len(set(tokens)) != len(tokens):
            raise AxesError(f"orientation axes {text!r} repeat an axis")
    lin = np.array(sorted("xyz".index(t) for t in tokens if len(t) == 1), dtype=int)
    rot = np.array(sorted("xyz".index(t[1]) for t in tokens if len(t) == 2), dtype=int)
    if lin.size + rot.size > nv:
        raise AxesError(f"{lin.size + rot.size} task axes {text!r} for a {nv}-joint arm: an arm "
                        f"cannot track more axes than it has joints; choose at most {nv}")
    return lin, rot
