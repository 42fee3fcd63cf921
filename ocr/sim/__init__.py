"""Simulation: the plant, measurement models, trajectories and the closed loop."""

from ocr.sim.plant import Encoder, Friction, Plant
from ocr.sim.simulate import SimResult, Trajectory, simulate

__all__ = ["Encoder", "Friction", "Plant", "SimResult", "Trajectory", "simulate"]
