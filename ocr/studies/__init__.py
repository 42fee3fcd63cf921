"""Studies across runs: metrics for redundant arms (self-motion, joint-limit margin,
manipulability, effort) and the comparisons built on them."""

from ocr.studies.metrics import (
    JointLimitMargin,
    Manipulability,
    NullSpaceDrift,
    TorqueEffort,
    joint_limit_margin,
    manipulability,
    null_space_drift,
    redundancy_metrics,
    torque_effort,
)

__all__ = [
    "JointLimitMargin",
    "Manipulability",
    "NullSpaceDrift",
    "TorqueEffort",
    "joint_limit_margin",
    "manipulability",
    "null_space_drift",
    "redundancy_metrics",
    "torque_effort",
]
