"""Which backend runs the hot path: the compiled extension (``ocr._native``) or pure Python.

``pip install`` compiles the extension when a C++17 compiler is there (see CMakeLists.txt) and
records the pin version it was built against in ``ocr/_native_info.py``. Pinocchio's libraries
carry no version suffix, so the extension is only safe against that exact pin: it is loaded only
when the installed pin is the same, and otherwise the Python backend runs, with one warning.

A class with a compiled path takes ``backend = "auto" | "python" | "compiled"``; ``OCR_BACKEND``
in the environment forces it for every class (``OCR_BACKEND=python`` for a reference run,
``OCR_BACKEND=compiled`` to make sure). ``"auto"`` is the compiled backend when it is available.
Asking for ``"compiled"`` when it is not is a :class:`~ocr.exceptions.BackendError` (one line,
with the reason).
"""

from __future__ import annotations

import os
import warnings
from functools import cache
from types import ModuleType

from ocr.exceptions import BackendError

__all__ = ["BACKENDS", "ENV_VAR", "BackendWarning", "compiled_module", "compiled_status",
           "describe", "loaded_module", "requested", "resolve"]

BACKENDS = ("auto", "python", "compiled")
"""The values of a ``backend`` argument and of ``OCR_BACKEND``."""

ENV_VAR = "OCR_BACKEND"
"""The environment variable that forces the backend of every class."""


class BackendWarning(UserWarning):
    """The compiled backend is installed but cannot be used (shown once per process)."""


def _installed_pin() -> str:
    import pinocchio

    return str(pinocchio.__version__)


@cache
def _load() -> tuple[ModuleType | None, str, bool]:
    """(the extension or None, why not or its pin version, whether it was a version mismatch)."""
    try:
        from ocr import _native_info as info
    except ImportError:
        return None, ("not built (a source checkout, or an install whose compile failed: "
                      "`pip install -v .` shows why)"), False
    if not getattr(info, "BUILT", False):
        reason = getattr(info, "REASON", "") or "no reason recorded"
        return None, f"not built at install: {reason}", False
    built, installed = str(info.PIN_VERSION), _installed_pin()
    if built != installed:
        return None, (f"built against pin {built} but pin {installed} is installed (reinstall "
                      "ocr-control to rebuild it)"), True
    try:
        from ocr import _native
    except ImportError as exc:
        return None, f"the extension does not load: {' '.join(str(exc).split())}", False
    return _native, f"pin {built}", False


def compiled_status() -> tuple[bool, str]:
    """(whether the compiled backend can run, the pin it was built against or why not); no
    warning."""
    module, why, _ = _load()
    return module is not None, why


def describe() -> str:
    """One line for ``ocr --version`` and ``ocr inspect``: ``compiled backend: yes (pin X)`` or
    ``compiled backend: no: <reason>``."""
    ok, why = compiled_status()
    return f"compiled backend: yes ({why})" if ok else f"compiled backend: no: {why}"


_warned = False


def compiled_module() -> ModuleType | None:
    """The extension, or None when it cannot run (a pin mismatch warns, once per process)."""
    global _warned
    module, why, mismatch = _load()
    if mismatch and not _warned:
        _warned = True
        warnings.warn(f"the compiled backend is off: {why}; running the Python backend",
                      BackendWarning, stacklevel=3)
    return module


def loaded_module() -> ModuleType:
    """The extension, for a caller that :func:`resolve` sent to ``"compiled"``.

    Raises:
        BackendError: the extension cannot run (it could when the backend was resolved).
    """
    module = compiled_module()
    if module is None:
        raise BackendError(f"the compiled backend is unavailable: {compiled_status()[1]}; "
                           "use backend 'auto' or 'python'")
    return module


def requested(backend: str = "auto") -> str:
    """The backend asked for: ``OCR_BACKEND`` when set, else ``backend``; checked."""
    env = os.environ.get(ENV_VAR, "").strip()
    choice, source = (env.lower(), ENV_VAR) if env else (backend, "backend")
    if choice not in BACKENDS:
        raise BackendError(f"{source} = {choice!r} must be one of {', '.join(BACKENDS)}")
    return choice


def resolve(backend: str = "auto") -> str:
    """``"compiled"`` or ``"python"``: the backend that runs for a ``backend`` argument, under
    ``OCR_BACKEND``.

    Raises:
        BackendError: a bad value, or ``"compiled"`` asked for when it is not available.
    """
    choice = requested(backend)
    if choice == "python":
        return "python"
    module = compiled_module()
    if module is not None:
        return "compiled"
    if choice == "compiled":
        forced = f" ({ENV_VAR}=compiled)" if os.environ.get(ENV_VAR, "").strip() else ""
        raise BackendError(f"the compiled backend was asked for{forced} but is unavailable: "
                           f"{compiled_status()[1]}; use backend 'auto' or 'python'")
    return "python"
