"""What a run's report must say besides its status: joints past their position limits, and a
torque saturated for a large share of the run.

The thresholds are stated once, here:

- A joint is *past a limit* when its position is beyond ``[lower, upper]`` by more than
  :data:`LIMIT_TOLERANCE` (1e-3 rad, or m for a prismatic joint). Two figures: at the last
  sample (``ended_past_limits``: where the run left the arm) and anywhere in the run
  (``max_limit_excess``: the largest excursion, with its time).
- A run is *saturated* when some joint was at its torque bound in at least
  :data:`SATURATION_WARNING` (20 %) of the samples (``saturation_any``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocr.robots.joints import JointInfo

__all__ = ["LIMIT_TOLERANCE", "SATURATION_WARNING", "THRESHOLDS", "LimitExcess",
           "limit_excess", "run_flags", "run_warnings", "status_text"]

LIMIT_TOLERANCE = 1e-3
"""How far beyond a position limit a joint may be before the run is reported past it
[rad, or m for a prismatic joint]."""
SATURATION_WARNING = 0.2
"""Share of the samples with any joint at its torque bound from which a run is reported
saturated."""
THRESHOLDS = {"limit_tolerance": LIMIT_TOLERANCE, "saturation_warning": SATURATION_WARNING}
"""Both thresholds, as ``summary.json`` records them."""


@dataclass(frozen=True)
class LimitExcess:
    """A joint beyond one of its position limits."""

    joint: str
    """Joint name."""
    limit: str
    """Which limit it is beyond: ``"lower"`` or ``"upper"``."""
    bound: float
    """That limit [rad or m]."""
    position: float
    """The joint's position then [rad or m]."""
    by: float
    """How far beyond the limit, > 0 [rad or m]."""
    unit: str
    """``"rad"`` or ``"m"``."""
    time: float
    """When [s]."""

    def describe(self) -> str:
        """``"panda_joint4 at -3.190 rad, 0.120 rad below its lower limit -3.070 rad"``."""
        side = "below" if self.limit == "lower" else "above"
        return (f"{self.joint} at {self.position:.3f} {self.unit}, {self.by:.3f} {self.unit} "
                f"{side} its {self.limit} limit {self.bound:.3f} {self.unit}")


def _excess(q: np.ndarray, joints: JointInfo) -> tuple[np.ndarray, np.ndarray]:
    """(amount beyond the nearer limit, 1 if it is the upper one) of shape (K, limited)."""
    idx = np.array([j.index for j in joints.limits], dtype=int)
    lo = np.array([j.lower for j in joints.limits])
    hi = np.array([j.upper for j in joints.limits])
    pos = q[:, idx]
    below, above = lo - pos, pos - hi
    with np.errstate(invalid="ignore"):
        excess = np.maximum(below, above)
    return np.where(np.isfinite(excess), excess, -np.inf), above > below


def limit_excess(t: np.ndarray, q: np.ndarray, joints: JointInfo
                 ) -> tuple[list[LimitExcess], LimitExcess | None]:
    """The joints past a limit at the last sample (largest first) and the largest excursion
    beyond a limit over the run, each by more than :data:`LIMIT_TOLERANCE`.

    Args:
        t: Sample times [s], of shape (K,).
        q: Configurations, of shape (K, nq).
        joints: The arm's joints (:meth:`JointInfo.of`).
    """
    q = np.asarray(q, dtype=float)
    if not joints.limits or q.ndim != 2 or q.shape[0] == 0:
        return [], None
    excess, upper = _excess(q, joints)

    def record(k: int, j: int) -> LimitExcess:
        limit = joints.limits[j]
        side = "upper" if upper[k, j] else "lower"
        return LimitExcess(limit.name, side, limit.upper if upper[k, j] else limit.lower,
                           float(q[k, limit.index]), float(excess[k, j]), limit.unit,
                           float(t[k]))

    last = len(t) - 1
    ended = [record(last, int(j)) for j in np.argsort(-excess[last])
             if excess[last, j] > LIMIT_TOLERANCE]
    k, j = np.unravel_index(np.argmax(excess), excess.shape)
    worst = record(int(k), int(j)) if excess[k, j] > LIMIT_TOLERANCE else None
    return ended, worst


def run_flags(ended: list[LimitExcess] | None, worst: LimitExcess | None,
              saturation_any: float | None) -> list[str]:
    """Machine-readable flags: ``"past-limits"`` (anywhere in the run), ``"ended-past-limits"``
    (at the last sample), ``"saturated"`` (see the module docstring)."""
    flags = []
    if worst is not None:
        flags.append("past-limits")
    if ended:
        flags.append("ended-past-limits")
    if saturation_any is not None and saturation_any >= SATURATION_WARNING:
        flags.append("saturated")
    return flags


def run_warnings(ended: list[LimitExcess] | None, worst: LimitExcess | None,
                 saturation_any: float | None) -> list[str]:
    """One sentence per thing the report must say (empty when all is well)."""
    out = []
    if ended:
        out.append("ended past a joint limit: " + "; ".join(e.describe() for e in ended))
    if worst is not None and not (ended and ended[0].joint == worst.joint
                                  and ended[0].time == worst.time):
        out.append(f"went past a joint limit, most at t = {worst.time:.2f} s: "
                   f"{worst.describe()}")
    if saturation_any is not None and saturation_any >= SATURATION_WARNING:
        out.append(f"saturated {100 * saturation_any:.1f} % of the time (some joint at its "
                   f"torque bound; reported from {100 * SATURATION_WARNING:.0f} %)")
    return out


def status_text(status: str, flags: list[str]) -> str:
    """The status column of a report: ``"completed, past limits, saturated"``."""
    words = {"past-limits": "past limits", "saturated": "saturated"}
    return ", ".join([status, *(words[f] for f in flags if f in words)])
