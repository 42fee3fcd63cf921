"""Simulation: the plant, measurement models, trajectories, reachability, joint-limit
feasibility, singular starts, plant-model mismatch and the closed loop."""

from ocr.sim.feasibility import FeasibilityWarning, PathFeasibility, check_feasible, ensure_feasible
from ocr.sim.mismatch import Mismatch, perturb_model, scale_masses
from ocr.sim.plant import Encoder, Friction, JointLimits, Plant
from ocr.sim.posture import SingularStartWarning, start_conditioning, well_conditioned_start
from ocr.sim.protocol import SimulatedPlant
from ocr.sim.reach import ReachabilityWarning, check_reachable, ensure_reachable
from ocr.sim.simulate import SimResult, Trajectory, simulate
from ocr.sim.trajectories import TaskTrajectory
from ocr.sim.trajectory_spec import TRAJECTORY_TYPES, make_trajectory

__all__ = [
    "TRAJECTORY_TYPES",
    "Encoder",
    "FeasibilityWarning",
    "Friction",
    "JointLimits",
    "Mismatch",
    "PathFeasibility",
    "Plant",
    "ReachabilityWarning",
    "SimResult",
    "SimulatedPlant",
    "SingularStartWarning",
    "TaskTrajectory",
    "Trajectory",
    "check_feasible",
    "check_reachable",
    "ensure_feasible",
    "ensure_reachable",
    "make_trajectory",
    "perturb_model",
    "scale_masses",
    "simulate",
    "start_conditioning",
    "well_conditioned_start",
]
