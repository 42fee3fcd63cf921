"""Update rules of the optimal part: how the optimiser's state moves each period.

Both rules descend the same cost I = ½ wᵀ K_o w, w = α e + ė, through the closed-loop
sensitivities (∂w/∂(state) = −G):

- ``"gradient"``: the paper's step (11), τ_o ← τ_o + s ⊙ (Gᵀ K_o w) on a joint-torque state,
  with s = γ T_s (flow reading) or γ (per-sample reading). Its scale depends on the arm (G does),
  so γ needs per-arm tuning.
- ``"gauss-newton"``: a damped Gauss-Newton (Levenberg-Marquardt) step on a task-force state F_o,
  τ_o = J(q)ᵀ F_o (so τ_o is always in the span of Jᵀ and cannot pump torque into the null
  space). With G = ∂(−w)/∂F_o of shape (m, m), the step asks the predicted w to shrink by the
  fraction η = T_s / T_c per period:

      ΔF = η (Gᵀ K_o G + λ I)⁻¹ Gᵀ K_o w,   λ = λ_rel trace(Gᵀ K_o G) / m,

  the minimiser of ½ |η w − G ΔF|²_{K_o} + ½ λ |ΔF|². Scaling the arm's masses (hence G by
  1/c) scales ΔF by c: the closed loop is the same, and one time constant T_c [s] fits arms
  of every scale (not PD loops of every speed: on a position task with n = m the default is
  longer where the PD's slowest mode is slow, :func:`ocr.control.defaults.default_time_constant`).
  η ramps linearly from 0 over the first T_c (``ramp``), while S is still small.

The Gauss-Newton rule has a guard (``guard``, :func:`guard_step`): each step predicts that w,
hence I, shrinks on the time scale T_c. When the cost I averaged over windows of
:data:`~ocr.control.constants.GUARD_WINDOW` T_c instead grows by more than
:data:`~ocr.control.constants.GUARD_GROWTH` from each window to the next
:data:`~ocr.control.constants.GUARD_RISES` times in a row, up to a level above every earlier
window's (the start's transient included), or does the same over the shorter windows of
:data:`~ocr.control.constants.GUARD_FAST_WINDOW` T_c watched beside them (a burst that has
peaked before three long windows are over), the optimiser's own prediction has failed (its
sensitivity model no longer describes the loop: a joint held at a limit, a saturated wrist, a
whip). It also trips when the step or the sensitivities stop being finite
(a light joint chattering in and out of saturation makes the sampled loop's linearisation
unstable, and S overflows while the loop itself stays bounded). The guard then trips: no more
steps, F_o relaxes to zero with the time constant T_c and an integral of the error started at
the trip takes over, and the null-space posture spring fades out as well while its limit
barrier and damper stay (``handback``): a bumpless transfer to the PID with gravity that keeps
the joints off their limits (:func:`ocr.control.period._handed_back`). The hand-back is kept
while it helps (``rearm``, :func:`handback_step`): when, :data:`~ocr.control.constants.GUARD_REARM`
windows after the trip, an unsaturated window's mean cost is still above the tripping
window's, the PID is losing the path as well, and the optimiser takes the loop again from the
force the hand-back reached, with fresh sensitivities (a trip on non-finite values is never
re-armed). A re-armed optimiser is on probation: it is handed back again as soon as a window's
mean cost exceeds :data:`~ocr.control.constants.GUARD_RETRIP` times the re-arming window's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocr.control.constants import (
    GUARD_FAST_WINDOW,
    GUARD_GROWTH,
    GUARD_REARM,
    GUARD_RETRIP,
    GUARD_RISES,
    GUARD_WINDOW,
    LM_DAMPING,
    TIME_CONSTANT,
)
from ocr.control.gains import as_vector
from ocr.exceptions import GainError

__all__ = ["GUARD_OFF", "GUARD_TRIPPED", "HANDBACKS", "UPDATE_RULES", "GaussNewtonGains", "Guard",
           "clamp_task_force", "gauss_newton_step", "guard_step", "handback_step", "rearmed_level",
           "tripped_guard"]

UPDATE_RULES = ("gradient", "gauss-newton")
HANDBACKS = ("pid", "barrier", "nullspace")
"""What the guard's hand-back keeps of the null-space terms (:class:`GaussNewtonGains`)."""


@dataclass(frozen=True)
class GaussNewtonGains:
    """Settings of the Gauss-Newton update rule.

    Attributes:
        time_constant: T_c [s]: the predicted w shrinks by T_s / T_c per period; > 0.
        damping: λ relative to trace(Gᵀ K_o G) / m, dimensionless, > 0.
        ramp: Ramp the rate η linearly from 0 to T_s / T_c over the first T_c.
        guard: Hand the loop back to the stabilising part when the cost rises persistently
            (:func:`guard_step`).
        handback: What of the null-space terms the hand-back keeps (:data:`HANDBACKS`):
            ``"pid"`` fades them all, ``"barrier"`` fades the posture spring and damper but
            keeps the joint-limit barrier, ``"nullspace"`` keeps them all.
        rearm: Give the loop back to the optimiser when the hand-back has not brought the
            cost down (:func:`handback_step`); false keeps the hand-back for the rest of the run.
        window: The guard's window, in time constants T_c (:meth:`guard_window`), > 0: shorter
            windows catch a fast burst sooner and trip on faster noise.
        fast_window: The guard's fast windows, in time constants T_c
            (:meth:`guard_fast_window`), watched beside the others; 0: none.
    """

    time_constant: float = TIME_CONSTANT
    damping: float = LM_DAMPING
    ramp: bool = True
    guard: bool = True
    handback: str = "barrier"
    rearm: bool = True
    window: float = GUARD_WINDOW
    fast_window: float = GUARD_FAST_WINDOW

    @classmethod
    def create(cls, time_constant: float = TIME_CONSTANT, damping: float = LM_DAMPING,
               ramp: bool = True, guard: bool = True, handback: str = "barrier",
               rearm: bool = True, window: float = GUARD_WINDOW,
               fast_window: float = GUARD_FAST_WINDOW) -> GaussNewtonGains:
        """Validated settings.

        Raises:
            GainError: a non-positive or non-finite time constant, damping or window, a
                negative or non-finite fast window, or an unknown hand-back.
        """
        tc = float(as_vector(time_constant, 1, "time_constant", sign="positive")[0])
        lam = float(as_vector(damping, 1, "damping", sign="positive")[0])
        span = float(as_vector(window, 1, "guard_window", sign="positive")[0])
        fast = float(as_vector(fast_window, 1, "guard_fast_window", sign="nonnegative")[0])
        for key, value in (("ramp", ramp), ("guard", guard), ("guard_rearm", rearm)):
            if not isinstance(value, bool):
                raise GainError(f"{key} must be true or false, got {value!r}")
        if handback not in HANDBACKS:
            raise GainError(f"guard_handback {handback!r} is not one of {', '.join(HANDBACKS)}")
        return cls(tc, lam, ramp, guard, handback, rearm, span, fast)

    def guard_window(self, sample_time: float) -> int:
        """Samples per window of the guard: ``window`` T_c / T_s, at least 1."""
        return max(1, round(self.window * self.time_constant / sample_time))

    def guard_fast_window(self, sample_time: float) -> int:
        """Samples per fast window: ``fast_window`` T_c / T_s, at least 1, or 0 (none)."""
        if not self.fast_window > 0.0:
            return 0
        return max(1, round(self.fast_window * self.time_constant / sample_time))

    def rate(self, elapsed: float, sample_time: float) -> float:
        """η at ``elapsed`` seconds since the start: T_s / T_c, ramped over the first T_c."""
        if sample_time > self.time_constant:
            raise GainError(f"time_constant {self.time_constant:g} s is shorter than the "
                            f"sample time {sample_time:g} s")
        eta = sample_time / self.time_constant
        if self.ramp and elapsed < self.time_constant:
            eta *= elapsed / self.time_constant
        return eta


def gauss_newton_step(g: np.ndarray, w: np.ndarray, k_o: np.ndarray, eta: float,
                      damping: float, weights: np.ndarray | None = None) -> np.ndarray:
    """ΔF = η (Gᵀ K G + λ W⁻²)⁻¹ Gᵀ K w, K = W K_o W, λ = damping · trace(W Gᵀ K G W) / m.

    W = diag(weights) makes the axes commensurate (metres per unit: 1 on linear axes, the
    task's length scale on rotational ones, :attr:`ocr.kinematics.tasks.Task.weights`): the
    step is the plain one in the weighted coordinates W w [m/s] and W⁻¹ F [N], so K_o and λ
    mean the same on every axis. Without weights (a position task) W = I.

    Args:
        g: G = −∂w/∂F_o, of shape (m, m) ([m/(N s)] on linear axes).
        w: α e + ė, of shape (m,) ([m/s] on linear axes).
        k_o: Diagonal of K_o (on the weighted w), of shape (m,).
        eta: Fraction of w to remove this period.
        damping: λ relative to the mean eigenvalue of the weighted Gᵀ K_o G.
        weights: Diagonal of W, of shape (m,), or None for W = I.

    Returns:
        ΔF [N, N m], of shape (m,); zero while G is zero (at the first sample), NaN when
        Gᵀ K G overflows.
    """
    if weights is not None:
        g = weights[:, None] * g * weights[None, :]
        return weights * gauss_newton_step(g, weights * w, k_o, eta, damping)
    kg = k_o[:, None] * g
    normal = g.T.dot(kg)
    scale = float(np.trace(normal)) / normal.shape[0]
    if scale == np.inf:  # G overflowed: no step means anything (the guard hands back)
        return np.full(g.shape[1], np.nan)
    if not (scale > 0.0) or eta == 0.0:
        return np.zeros(g.shape[1])
    normal.reshape(-1)[::normal.shape[0] + 1] += damping * scale
    return eta * np.linalg.solve(normal, kg.T.dot(w))


def clamp_task_force(force: np.ndarray, J: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """F_o scaled down so that every |Jᵀ F_o| stays within the torque bound.

    Args:
        force: F_o [N], of shape (m,).
        J: Task Jacobian at the sample, of shape (m, n).
        bound: Per-joint torque bound [N m], of shape (n,).

    Returns:
        F_o / max(1, max_i |(Jᵀ F_o)_i| / bound_i), of shape (m,).
    """
    ratio = float(np.max(np.abs(J.T.dot(force)) / bound))
    return force / ratio if ratio > 1.0 else force


_FAST_OFF = (0.0, 0.0, 0.0, 0)
"""The fast windows' four entries of a guard that is not watching them (tripped, or fresh)."""
GUARD_OFF = (0.0, 0.0, 0.0, 0, *_FAST_OFF, False)
"""The guard's state at the start of a run: (sum of I in the window, previous window's mean of
I, highest window mean of I so far, consecutive rises; the same four for the fast windows;
tripped). After a re-arm the third entry is instead −(the re-arming window's mean), negative:
the level of the probation (:func:`handback_step`, :func:`rearmed_level`); a guard that never
tripped has it ≥ 0."""
GUARD_TRIPPED = (1.0, np.inf, 0.0, 0, *_FAST_OFF, True)
"""The guard's state when it trips on a step or sensitivities that are not finite: a tripped
guard holds (share of the null-space torque still applied, fading from 1; the tripping
window's mean of I, here infinite: never re-armed; sum of I in the current window since the
trip; samples since the trip; four zeros; True)."""

Guard = tuple[float, float, float, int, float, float, float, int, bool]


def _window_step(total: float, previous: float, record: float, rises: int, cost: float,
                 samples: int, window: int) -> tuple[float, float, float, int, bool | None]:
    """One sample of one time scale's windows: (total, previous, record, rises, trip), trip
    None before a window's end."""
    total += cost
    if (samples + 1) % window:
        return total, previous, record, rises, None
    mean = total / window
    rises = rises + 1 if previous > 0.0 and mean > GUARD_GROWTH * previous else 0
    if record < 0.0:  # re-armed: on probation at the re-arming level (the record is not kept)
        return 0.0, mean, record, rises, bool(rises >= GUARD_RISES
                                              or mean > GUARD_RETRIP * -record)
    return 0.0, mean, max(record, mean), rises, bool(rises >= GUARD_RISES and mean > record)


def guard_step(guard: Guard, cost: float, samples: int, window: int,
               fast_window: int = 0) -> Guard:
    """The guard's state after one more sample of the cost.

    Args:
        guard: The state (:data:`GUARD_OFF` at the start).
        cost: I = ½ wᵀ K w at this sample.
        samples: Samples before this one since the start.
        window: Samples per window (:meth:`GaussNewtonGains.guard_window`).
        fast_window: Samples per fast window (:meth:`GaussNewtonGains.guard_fast_window`);
            0: no fast windows.

    Returns:
        The next state. At the end of each window its mean of I is compared with the previous
        window's: a growth past :data:`GUARD_GROWTH` is a rise, anything else resets the count.
        The guard trips (until a re-arm, :func:`handback_step`) after :data:`GUARD_RISES`
        rises in a row that end above every earlier window's mean: a cost that grows
        persistently past the start's transient. The fast windows run the same rule on their
        own time scale (a burst that outgrows the long windows) from the end of the first long
        window on (the start's transient is the long windows' to judge), with their own record,
        started at the long windows' level; the guard trips on either. The second entry of a
        tripping state is the tripping window's mean (:func:`tripped_guard`).
    """
    if guard[-1]:
        return guard
    total, previous, record, rises, trip = _window_step(*guard[:4], cost, samples, window)
    f_total, f_previous, f_record, f_rises, f_trip = guard[4], guard[5], guard[6], guard[7], None
    if fast_window > 0 and samples >= window:  # after the first long window (the start's)
        if samples == window:  # the fast windows start at the long windows' level
            f_record = abs(record)
        f_total, f_previous, f_record, f_rises, f_trip = _window_step(
            f_total, f_previous, f_record, f_rises, cost, samples - window, fast_window)
    if f_trip and not trip:  # tripped on the fast windows: their mean is the level
        previous = f_previous
    return (total, previous, record, rises, f_total, f_previous, f_record, f_rises,
            bool(trip or f_trip))


def rearmed_level(guard: Guard) -> float | None:
    """The re-arming window's mean of I of a re-armed guard on probation, or None."""
    return None if guard[-1] or guard[2] >= 0.0 else -guard[2]


def tripped_guard(guard: Guard) -> Guard:
    """The state of a guard that has just tripped (:data:`GUARD_TRIPPED`'s layout), from the
    tripping state of :func:`guard_step` (whose second entry is the tripping window's mean)."""
    return 1.0, guard[1], 0.0, 0, *_FAST_OFF, True


def handback_step(guard: Guard, cost: float, window: int, saturated: bool = False,
                  after: int | None = None) -> tuple[Guard, bool]:
    """A tripped guard's state after one more sample of the cost, and whether to re-arm.

    Args:
        guard: A tripped state (:func:`tripped_guard`, then this function's).
        cost: I = ½ wᵀ K w at this sample, under the hand-back.
        window: Samples per window (:meth:`GaussNewtonGains.guard_window`).
        saturated: Whether a joint's torque is at its bound at this sample: its window does
            not count (a saturated PID has no torque the optimiser could add, and the
            sensitivities, restarted from zero, stay zero on joints held at their bounds).
        after: Windows after the trip before a re-arm; default :data:`GUARD_REARM`.

    Returns:
        The next state and False; or, at the end of a window at least ``after`` windows after
        the trip, without a saturated sample, whose mean of I is above the tripping window's
        (the hand-back has not brought the cost down), a guard watching again on probation
        (:data:`GUARD_OFF` with that mean as its previous window and −mean as its record: it
        also trips above :data:`GUARD_RETRIP` times that mean, :func:`guard_step`) and True.
    """
    share, tripping, total, count = guard[:4]
    after = GUARD_REARM if after is None else after
    total, count = (-np.inf if saturated else total + cost), count + 1  # −∞: a void window
    if count % window:
        return (share, tripping, total, count, *_FAST_OFF, True), False
    mean = total / window
    if count >= after * window and mean > tripping:
        return (0.0, mean, -mean, 0, *_FAST_OFF, False), True
    return (share, tripping, 0.0, count, *_FAST_OFF, True), False
