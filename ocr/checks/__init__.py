"""Self-checks: every analytical derivative against central finite differences, the closed-loop
sensitivities against the finite-difference sensitivity of the simulated loop, the forward
kinematics against a second URDF parser, and the plant engines against each other. ``ocr verify``
runs them; each returns :class:`Check` rows."""

from ocr.checks.closed_loop import SensitivityComparison, compare_sensitivities, verify_closed_loop
from ocr.checks.crosscheck import crosscheck_forward_kinematics
from ocr.checks.engines import EngineComparison, compare_engines, mujoco_available, verify_engines
from ocr.checks.finite_diff import fd_derivative, fd_task_derivatives
from ocr.checks.kinematics import Check, relative_error, verify_kinematics
from ocr.checks.task_derivatives import moving_target, task_derivative_pairs, verify_task

__all__ = ["Check", "EngineComparison", "SensitivityComparison", "compare_engines",
           "compare_sensitivities", "crosscheck_forward_kinematics", "fd_derivative",
           "fd_task_derivatives", "moving_target", "mujoco_available", "relative_error",
           "task_derivative_pairs", "verify_closed_loop", "verify_engines", "verify_kinematics",
           "verify_task"]
