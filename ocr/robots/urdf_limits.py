"""Limits and input checks applied to a URDF before Pinocchio sees it.

* **Size.** Pinocchio's data grows as nv³ (a 500-joint chain takes 8 GB and 25 s to load, 4000
  links crash its parser), so a URDF may have at most :func:`max_movable_joints` movable joints
  (default :data:`DEFAULT_MAX_MOVABLE_JOINTS` = 256, well above any real arm) and
  :data:`LINKS_PER_JOINT` times as many links; the environment variable ``OCR_MAX_JOINTS``
  raises (or lowers) the cap.
* **Encoding.** The file is decoded per its byte-order mark (UTF-8, UTF-16, UTF-32) or its XML
  declaration (``<?xml version="1.0" encoding="ISO-8859-1"?>``), else as UTF-8; undecodable
  text is refused in one line.
* **Mimic joints** (``<mimic>``) are not supported: a one-line :class:`URDFWarning` says that
  the joint moves independently, unless it is locked.
* **Inertias** whose principal moments violate the triangle inequality (``I1 + I2 >= I3``, which
  every rigid body satisfies) are physically impossible: a one-line :class:`URDFWarning`, not a
  refusal (simulating them is still well defined).
"""

from __future__ import annotations

import codecs
import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping

import numpy as np

from ocr.exceptions import URDFError

__all__ = ["DEFAULT_MAX_MOVABLE_JOINTS", "LINKS_PER_JOINT", "MAX_JOINTS_ENV", "URDFWarning",
           "check_lock_values", "check_size", "decode_urdf", "max_movable_joints",
           "warn_impossible_inertia", "warn_mimic"]

DEFAULT_MAX_MOVABLE_JOINTS = 256
LINKS_PER_JOINT = 4
MAX_JOINTS_ENV = "OCR_MAX_JOINTS"
_MOVABLE = ("revolute", "continuous", "prismatic", "floating", "planar")
_BOMS = ((codecs.BOM_UTF32_LE, "utf-32"), (codecs.BOM_UTF32_BE, "utf-32"),
         (codecs.BOM_UTF8, "utf-8-sig"), (codecs.BOM_UTF16_LE, "utf-16"),
         (codecs.BOM_UTF16_BE, "utf-16"))
_DECLARATION = re.compile(rb"""^\s*<\?xml[^>]*?encoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")
_DECLARATION_TEXT = re.compile(r"^\s*<\?xml[^>]*\?>")


class URDFWarning(UserWarning):
    """A URDF that loads but describes something physically impossible."""


def max_movable_joints() -> int:
    """The cap on movable joints: ``$OCR_MAX_JOINTS`` if set, else 256.

    Raises:
        URDFError: the variable is not a positive whole number.
    """
    text = os.environ.get(MAX_JOINTS_ENV, "").strip()
    if not text:
        return DEFAULT_MAX_MOVABLE_JOINTS
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise URDFError(f"{MAX_JOINTS_ENV}={text!r} is not a positive whole number; unset it "
                        f"(default {DEFAULT_MAX_MOVABLE_JOINTS}) or give e.g. 512")
    return value


def check_size(root: ET.Element, source: str) -> None:
    """Refuse a URDF with more movable joints (or links) than the cap, before any model is built.

    Raises:
        URDFError: with the counts, the cap and the variable that raises it.
    """
    cap = max_movable_joints()
    joints = root.findall("joint")
    movable = sum(1 for j in joints if j.get("type") in _MOVABLE)
    links = len(root.findall("link"))
    if movable > cap or links > LINKS_PER_JOINT * cap:
        what = (f"{movable} movable joints (at most {cap})" if movable > cap else
                f"{links} links (at most {LINKS_PER_JOINT * cap})")
        raise URDFError(f"{source}: has {what}; the model would need memory growing as the cube "
                        f"of the joints. If you mean it, raise the cap: {MAX_JOINTS_ENV}="
                        f"{max(2 * cap, movable, -(-links // LINKS_PER_JOINT))}")


def decode_urdf(data: bytes, source: str) -> str:
    """URDF bytes as text, per the byte-order mark, else the XML declaration, else UTF-8.

    The XML declaration is removed from the text (it names the encoding of the bytes, not of
    the text).

    Raises:
        URDFError: unknown encoding, or bytes that are not in the encoding.
    """
    encoding = next((enc for bom, enc in _BOMS if data.startswith(bom)), None)
    if encoding is None and data[:4] in (b"<\0?\0", b"\0<\0?"):  # UTF-16 without a BOM
        encoding = "utf-16-le" if data[0] == ord("<") else "utf-16-be"
    declared = None if encoding else _DECLARATION.match(data)
    if declared:
        encoding = declared.group(1).decode("ascii")
    try:
        text = data.decode(encoding or "utf-8")
    except LookupError:
        raise URDFError(f"{source}: its XML declaration names the unknown encoding "
                        f"{encoding!r}; save the file as UTF-8 and fix the declaration") from None
    except UnicodeDecodeError as exc:
        fix = ("save it as UTF-8 or fix its declared encoding" if encoding else "save it as "
               "UTF-8, or declare its encoding, e.g. <?xml version=\"1.0\" "
               "encoding=\"ISO-8859-1\"?>")
        raise URDFError(f"{source}: byte {exc.start} is not {encoding or 'UTF-8'} text; {fix}"
                        ) from None
    return _DECLARATION_TEXT.sub("", text.lstrip("\ufeff"), count=1)


def check_lock_values(locks: Mapping[str, float], source: str) -> None:
    """Refuse a non-finite lock value before it reaches the URDF text (and the C++ parser).

    Raises:
        URDFError: a value is NaN or infinite.
    """
    for name, value in locks.items():
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise URDFError(f"{source}: cannot lock joint {name!r} at {value!r}; give a finite "
                            f"value [rad or m], e.g. --lock {name}=0")


def warn_mimic(urdf_text: str | ET.Element, source: str) -> None:
    """Warn (one line) about ``<mimic>`` joints that are not locked: ocr does not support the
    coupling, so such a joint moves as an independent joint.

    A warning, not a refusal: a free Panda hand (``lock={}``), whose second finger mimics the
    first, is a supported variant (the fingers move no frame on the hand).

    Args:
        urdf_text: The URDF after locking (locked joints are fixed and lose their ``<mimic>``).
        source: Name for the message.
    """
    import defusedxml.ElementTree as SafeET

    root = SafeET.fromstring(urdf_text) if isinstance(urdf_text, str) else urdf_text
    mimics = [(j.get("name"), m.get("joint")) for j in root.findall("joint")
              if (m := j.find("mimic")) is not None and j.get("type") != "fixed"]
    if mimics:
        (name, leader), more = mimics[0], len(mimics) - 1
        warnings.warn(f"{source}: joint {name!r} mimics joint {leader!r}"
                      f"{f' (and {more} more mimic joint(s))' if more else ''}; mimic joints are "
                      "not supported, it moves as an independent joint: lock it (--lock "
                      f"{name}=VALUE) to keep it still", URDFWarning, stacklevel=3)


def warn_impossible_inertia(links: Iterable, source: str) -> None:
    """Warn (once, one line) about links whose inertia violates the triangle inequality.

    Args:
        links: :class:`~ocr.robots.urdf_check.UrdfLink` records.
        source: Name for the message.
    """
    bad = []
    for link in links:
        if link.inertia is None:
            continue
        matrix = np.array(link.inertia, dtype=float)[[[0, 1, 2], [1, 3, 4], [2, 4, 5]]]
        moments = np.linalg.eigvalsh(matrix)  # ascending
        if moments[0] < 0:  # indefinite: refused by urdf_check, with its own message
            continue
        if moments[0] + moments[1] < moments[2] - 1e-9 * max(abs(moments[2]), 1e-300):
            bad.append((link.name, moments))
    if bad:
        name, m = bad[0]
        more = f" (and {len(bad) - 1} more link(s))" if len(bad) > 1 else ""
        warnings.warn(f"{source}: link {name!r} has principal moments of inertia "
                      f"{m[0]:.4g}, {m[1]:.4g}, {m[2]:.4g}, violating I1 + I2 >= I3, which no "
                      f"rigid body does{more}; check its <inertia>", URDFWarning, stacklevel=3)
