"""Default values shared by the controllers, their gain records and the configuration schema.

One home for each number: signatures, the registry's keys and the arm-scaled defaults of
:mod:`ocr.control.defaults` read them from here.
"""

from __future__ import annotations

__all__ = ["GUARD_FAST_WINDOW", "GUARD_GROWTH", "GUARD_INTEGRAL_TIME", "GUARD_REARM",
           "GUARD_RETRIP", "GUARD_RISES", "GUARD_WINDOW",
           "LIMIT_BAND", "LIMIT_DAMPING", "LIMIT_DAMPING_BAND", "LIMIT_DAMPING_HOLD", "LIMIT_RATIO",
           "LM_DAMPING", "LOOP_RATIO", "MAX_TAU_O", "MAX_TIME_CONSTANT", "NULL_REGULARISATION",
           "SAMPLE_TIME", "TIME_CONSTANT"]

SAMPLE_TIME = 1e-3
"""Control period T_s [s] (the paper's 1 kHz)."""
TIME_CONSTANT = 0.02
"""Gauss-Newton time constant T_c [s]: the predicted w shrinks by T_s / T_c per period (the
default on an arm with as many joints as task axes may be longer:
:func:`ocr.control.defaults.default_time_constant`)."""
LOOP_RATIO = 0.2
"""T_c σ_min of the default time constant on an arm with n = m: T_c = LOOP_RATIO / σ_min where
that is longer than TIME_CONSTANT, σ_min the slowest decay rate [1/s] of the stabilising PD at
the start (:mod:`ocr.control.loop_modes`). A PD that settles at 10/s or faster (both bundled
arms with n = m: 16-17/s) keeps 20 ms; 0.5 would slow them by 1.5-1.8× and most random arms
with n = m by about 2× (scripts/family_contest.py slices, docs/method.md)."""
MAX_TIME_CONSTANT = 0.25
"""Longest default T_c [s] (a start close to a singularity, where σ_min → 0)."""
LM_DAMPING = 1e-2
"""Gauss-Newton (Levenberg-Marquardt) damping λ relative to trace(Gᵀ K_o G) / m."""
LIMIT_BAND = 0.1
"""Band of each joint's range, as a fraction of it, where the limit barrier acts."""
LIMIT_RATIO = 16.0
"""Default limit-barrier stiffness k_l as a multiple of the posture stiffness K_n."""
LIMIT_DAMPING = 6.0
"""Default barrier damper c_l = LIMIT_DAMPING √(k_l / K_n) B_n (:mod:`ocr.control.nullspace`):
deep in the band, where c ≈ c_l δ/(2 s), the barrier's damping ratio is LIMIT_DAMPING / 2 times
the posture's."""
LIMIT_DAMPING_BAND = 0.5
"""Share of the barrier's band, next to the limit, where its damper acts: in the outer half the
barrier is soft, and a damper there only drags the task's own motion of the joint (random-66 on
the realistic plant: 2.81 mm with it, 0.247 without)."""
LIMIT_DAMPING_HOLD = 0.25
"""Margin, as a share of the barrier's band, below which its damper is held (at c_l): deeper,
a damper that kept growing would outrun the sampled loop (held only at δ/100, it reached
280 000/s on a panda joint's own inertia, the joint pushed past its limit in the saturated
panda run of tests/test_compiled_run.py)."""
NULL_REGULARISATION = 1e-3
"""ε of the null-space projector's J Jᵀ + ε I, relative to trace(J Jᵀ) / m."""
MAX_TAU_O = 1e4
"""Runaway bound on |τ_o| [N m]: exceeding it stops the run with an error."""
GUARD_WINDOW = 5.0
"""Window of the Gauss-Newton guard, in time constants T_c: the cost I is averaged over it."""
GUARD_FAST_WINDOW = 1.5
"""The guard's fast windows, in time constants T_c, watched beside the :data:`GUARD_WINDOW`
ones with the same rule: a burst that grows from 1 to 36 mm in 0.2 s (random-263-zero on the
realistic plant) is caught 0.17 s sooner, while a cost that grows by less than 2× per fast
window is still caught by the long ones (docs/comparison.md, "The guard's window")."""
GUARD_GROWTH = 2.0
"""Growth of the window-mean cost I from one window to the next that counts as a rise."""
GUARD_RISES = 3
"""Consecutive rises after which the guard hands the loop back to the stabilising part."""
GUARD_REARM = 5
"""Windows after a trip after which the guard gives the loop back to the optimiser when the
window-mean cost I is still above the tripping window's: the hand-back has not brought the
cost down, so the PID it handed to is losing the path too (random-311: the task inertia grows
19× along the path and the fixed-gain PID loses it, 25.3 mm handed back, 2.61 re-armed)."""
GUARD_RETRIP = 2.0
"""A re-armed optimiser is handed back again when a window-mean cost I exceeds this many times
the window's that re-armed it, however slowly it got there (random-33 on the realistic plant:
the cost grew 1.5× per window after its re-arm, under :data:`GUARD_GROWTH`, to 9× in 0.75 s;
66 mm re-armed, 21.5 with this, 21.9 handed back for good)."""
GUARD_INTEGRAL_TIME = 1.0
"""Integral time T_i [s] of the PID the guard hands the loop to: K_i = K_p / T_i (the default
PID's, :func:`ocr.control.defaults.default_pid_gains`)."""
