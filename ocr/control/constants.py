"""Default values shared by the controllers, their gain records and the configuration schema.

One home for each number: signatures, the registry's keys and the arm-scaled defaults of
:mod:`ocr.control.defaults` read them from here.
"""

from __future__ import annotations

__all__ = ["GUARD_GROWTH", "GUARD_INTEGRAL_TIME", "GUARD_RISES", "GUARD_WINDOW", "LIMIT_BAND",
           "LIMIT_DAMPING", "LIMIT_DAMPING_BAND", "LIMIT_DAMPING_HOLD", "LIMIT_RATIO",
           "LM_DAMPING", "MAX_TAU_O", "NULL_REGULARISATION", "SAMPLE_TIME", "TIME_CONSTANT"]

SAMPLE_TIME = 1e-3
"""Control period T_s [s] (the paper's 1 kHz)."""
TIME_CONSTANT = 0.02
"""Gauss-Newton time constant T_c [s]: the predicted w shrinks by T_s / T_c per period."""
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
GUARD_GROWTH = 2.0
"""Growth of the window-mean cost I from one window to the next that counts as a rise."""
GUARD_RISES = 3
"""Consecutive rises after which the guard hands the loop back to the stabilising part."""
GUARD_INTEGRAL_TIME = 1.0
"""Integral time T_i [s] of the PID the guard hands the loop to: K_i = K_p / T_i (the default
PID's, :func:`ocr.control.defaults.default_pid_gains`)."""
