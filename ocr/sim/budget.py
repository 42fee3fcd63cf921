"""Limits on the work a run may ask for, checked before anything is allocated.

A configuration or a flag can ask for absurd work (``--duration 1e9``, ``--sample-time
1e-15``, ``substeps = 100000000``): the run would end in a numpy allocation traceback, or hang
for days. :func:`check_budget` estimates the samples, the log's memory and the plant's steps up
front and refuses beyond the caps below, in one line naming the option that raises them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ocr.exceptions import ConfigError

__all__ = ["MAX_LOG_BYTES", "MAX_SAMPLES", "MAX_SUBSTEPS", "RunBudget", "check_budget",
           "check_duration"]

MAX_SAMPLES = 10_000_000
"""Default cap on the samples of one run (2.8 h simulated at 1 kHz); ``max_samples`` raises it."""
MAX_LOG_BYTES = 4 * 1024**3
"""Cap on the memory of one run's log [bytes] (4 GiB), raised together with ``max_samples``."""
MAX_SUBSTEPS = 1000
"""Cap on the plant's integration steps per control period."""


class RunBudget(NamedTuple):
    """What a run will cost."""

    samples: int
    """Control samples, the first at t = 0 included."""
    log_bytes: int
    """Memory of the time-series log [bytes]."""
    plant_steps: int
    """Plant integration steps."""


def check_duration(value: object, what: str = "duration") -> float:
    """A run's simulated time [s], or the one ConfigError every bad duration gets.

    The same words for ``--duration -1``, ``--duration 0``, ``--duration nan`` and a file's
    ``experiment.duration``: a positive, finite number of seconds.

    Args:
        value: The duration as given.
        what: How the message names it (``"--duration"``, ``"paper.toml: experiment.duration"``).

    Raises:
        ConfigError: not a number, or not finite and > 0.
    """
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(value, (int, float)) and number and math.isfinite(value) and value > 0:
        return float(value)
    shown = format(value, "g") if number else repr(value)
    raise ConfigError(f"{what} must be a positive number of seconds (e.g. 2), got {shown}")


def check_budget(duration: float, sample_time: float, *, nq: int, nv: int, m: int,
                 substeps: int = 1, max_samples: int | None = None) -> RunBudget:
    """The cost of a run, or a one-line ConfigError if it is beyond the caps.

    Args:
        duration: Simulated time [s].
        sample_time: Control period [s].
        nq, nv, m: Sizes of a configuration, a velocity and a task position.
        substeps: Plant integration steps per period.
        max_samples: Cap on the samples (default :data:`MAX_SAMPLES`); the log-memory cap
            scales with it.

    Raises:
        ConfigError: non-positive or non-finite values, a period longer than the run, or a run
            beyond the caps.
    """
    check_duration(duration)
    if not (math.isfinite(sample_time) and sample_time > 0):
        raise ConfigError(f"sample_time must be a positive number of seconds, "
                          f"got {sample_time!r}")
    if sample_time > duration:
        raise ConfigError(f"sample_time {sample_time:g} s is longer than the run "
                          f"({duration:g} s): the run would have no control step; shorten "
                          "sample_time or lengthen duration")
    if not (isinstance(substeps, int) and 1 <= substeps <= MAX_SUBSTEPS):
        raise ConfigError(f"plant substeps = {substeps!r} must be a whole number in 1.."
                          f"{MAX_SUBSTEPS}; a finer plant needs a shorter sample_time")
    cap = MAX_SAMPLES if max_samples is None else int(max_samples)
    samples = duration / sample_time + 1
    row = 8 * (nq + 5 * nv + 6 * m + 1) + nv  # float64 columns and the boolean mask
    log_bytes = samples * row
    byte_cap = MAX_LOG_BYTES * max(1.0, cap / MAX_SAMPLES)
    if samples > cap or log_bytes > byte_cap:
        raise ConfigError(
            f"a run of {duration:g} s at {sample_time:g} s is {samples:.3g} samples "
            f"({log_bytes / 1024**3:.3g} GiB of log), beyond the cap of {cap:.3g} samples "
            f"({byte_cap / 1024**3:.3g} GiB); shorten the run, or raise the cap with "
            "--max-samples N ([experiment] max_samples)")
    samples = int(round(duration / sample_time)) + 1
    return RunBudget(samples, int(samples * row), (samples - 1) * substeps)
