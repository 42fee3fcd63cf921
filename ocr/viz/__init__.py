"""Visualisation in meshcat: live in the browser (:mod:`ocr.viz.live`) or as a standalone HTML
recording (:mod:`ocr.viz.recording`), both drawing the scene of :mod:`ocr.viz.scene`.

meshcat is imported only when something is drawn, so importing this package is cheap.
"""

from __future__ import annotations

__all__ = ["ArmScene", "LiveViewer", "serve", "task_to_world", "write_html"]

_LAZY = {"ArmScene": "scene", "task_to_world": "scene", "LiveViewer": "live", "serve": "live",
         "write_html": "recording"}


def __getattr__(name: str):
    """Lazy access to the drawing API (keeps meshcat and tornado out of ``import ocr.viz``)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"ocr.viz.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'ocr.viz' has no attribute {name!r}")
