"""ocr: on-line optimal control of robot manipulators for Cartesian tracking, without inverse
kinematics.

The package is layered, data flowing one way: ``robots`` (models and task definitions) →
``kinematics`` (task kinematics and derivatives) → ``control`` (controllers) → ``sim``
(plant and closed-loop simulation) → ``experiments`` and ``studies`` → ``viz`` and ``cli``.
"""

from ocr.exceptions import OcrError

__version__ = "0.1.0"

__all__ = ["OcrError", "__version__"]
