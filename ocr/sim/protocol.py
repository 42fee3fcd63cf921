"""What the closed loop needs of a simulated robot: the protocol both plants satisfy.

:func:`ocr.sim.simulate.simulate` takes any object with these members: the Pinocchio plant
(:class:`ocr.sim.plant.Plant`, RK4 on ABA) and the MuJoCo plant
(:class:`ocr.sim.mujoco_plant.MujocoPlant`) both are one, and so is a user's own engine.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

__all__ = ["SimulatedPlant"]


@runtime_checkable
class SimulatedPlant(Protocol):
    """A simulated robot advanced one control period at a time under a held torque."""

    model: pin.Model
    """Pinocchio model of the plant (its configuration space, and for logging the true task
    values)."""
    substeps: int
    """Integration steps per control period (for the run's memory and time budget)."""

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float
             ) -> tuple[np.ndarray, np.ndarray]:
        """State (q (nq,), v (nv,)) after ``dt`` seconds with τ [N m] held."""
        ...

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic plus potential energy [J] at (q, v)."""
        ...
