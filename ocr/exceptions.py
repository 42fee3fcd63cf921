"""Exceptions raised by ocr.

Every error the library raises on bad input is a subclass of :class:`OcrError`, and its message
is one line that names the problem and the way out. The CLI turns these into exit code 2.
"""

from __future__ import annotations

__all__ = [
    "AxesError",
    "BackendError",
    "ConfigError",
    "DivergenceError",
    "ExecutorError",
    "FrameError",
    "GainError",
    "OcrError",
    "ResultsError",
    "RobotError",
    "TrajectoryError",
    "URDFError",
    "UnknownRobotError",
    "VisualizationError",
]


class OcrError(Exception):
    """Root of every error raised by ocr."""


class RobotError(OcrError):
    """A robot model could not be built or used as asked."""


class URDFError(RobotError):
    """A URDF file is missing, unreadable or physically invalid."""


class UnknownRobotError(RobotError):
    """A built-in robot name is not in the registry."""


class FrameError(RobotError):
    """An end-effector frame does not exist in the model."""


class AxesError(RobotError):
    """Task axes are not a subset of ``xyz`` or outnumber the joints."""


class GainError(OcrError):
    """Controller gains have the wrong size or sign."""


class DivergenceError(OcrError):
    """A simulation or controller state became non-finite or ran away."""


class TrajectoryError(OcrError):
    """A desired trajectory is ill-defined or unreachable."""


class ConfigError(OcrError):
    """An experiment or study configuration file is invalid."""


class ExecutorError(OcrError):
    """A study executor cannot be set up (worker count, missing Dask, unreachable scheduler)."""


class ResultsError(OcrError):
    """Results cannot be written or read (for instance, the folder exists)."""


class VisualizationError(OcrError):
    """The meshcat visualisation could not be set up."""


class BackendError(OcrError):
    """The compiled backend was asked for and cannot run, or a backend name is unknown."""
