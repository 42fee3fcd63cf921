"""Studies across runs: study files (grids and Monte Carlo samples over an experiment), the
resumable runner and where it executes, and metrics for redundant arms (self-motion, joint-limit
margin, manipulability, effort)."""

from ocr.studies.executors import (
    DaskExecutor,
    Executor,
    InProcessExecutor,
    ProcessExecutor,
    make_executor,
)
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
from ocr.studies.runner import StudyResult, read_results, run_study
from ocr.studies.study import RunSpec, Study
from ocr.studies.study_file import bundled_studies, load_study, parse_study, resolve_study

__all__ = [
    "DaskExecutor",
    "Executor",
    "InProcessExecutor",
    "JointLimitMargin",
    "Manipulability",
    "NullSpaceDrift",
    "ProcessExecutor",
    "RunSpec",
    "Study",
    "StudyResult",
    "TorqueEffort",
    "bundled_studies",
    "joint_limit_margin",
    "load_study",
    "make_executor",
    "manipulability",
    "null_space_drift",
    "parse_study",
    "read_results",
    "redundancy_metrics",
    "resolve_study",
    "run_study",
    "torque_effort",
]
