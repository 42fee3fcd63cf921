"""Simulation: the plant, measurement models, trajectories, reachability, plant-model mismatch
and the closed loop."""

from ocr.sim.mismatch import Mismatch, perturb_model, scale_masses
from ocr.sim.plant import Encoder, Friction, JointLimits, Plant
from ocr.sim.reach import ReachabilityWarning, check_reachable, ensure_reachable
from ocr.sim.simulate import SimResult, Trajectory, simulate
from ocr.sim.trajectories import TaskTrajectory
from ocr.sim.trajectory_spec import TRAJECTORY_TYPES, make_trajectory

__all__ = [
    "TRAJECTORY_TYPES",
    "Encoder",
    "Friction",
    "JointLimits",
    "Mismatch",
    "Plant",
    "ReachabilityWarning",
    "SimResult",
    "TaskTrajectory",
    "Trajectory",
    "check_reachable",
    "ensure_reachable",
    "make_trajectory",
    "perturb_model",
    "scale_masses",
    "simulate",
]
