"""MuJoCo as the plant: an independent simulator with the interface of :class:`ocr.sim.Plant`.

The controller's torque is held over each control period and MuJoCo takes ``substeps`` steps
of ``dt / substeps`` with its own integrator (RK4 by default, as our plant). Joint limits are on
by default, as MuJoCo's joint-limit constraints (soft constraints with MuJoCo's default
``solref``/``solimp``); continuous joints have none. URDF ``<dynamics damping>`` is optional and
off by default, as in :class:`ocr.sim.Plant`; armature, frictionloss and contacts are off.

Friction (:class:`ocr.sim.plant.Friction`): the viscous part is MuJoCo's joint damping, so it
acts inside every integrator stage as in our plant; the smoothed Coulomb part is an applied
torque evaluated at the start of each substep and held over it (MuJoCo has no smooth Coulomb
model; its frictionloss is a constraint, a different model). The encoder is applied by
:func:`ocr.sim.simulate`, as for every plant.

MuJoCo is an optional dependency (``pip install "ocr-control[mujoco]"``), imported when a plant
is made.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.exceptions import ConfigError, DivergenceError
from ocr.robots.model import RobotModel
from ocr.sim.mismatch import Mismatch
from ocr.sim.mujoco_model import build_mujoco_model, import_mujoco
from ocr.sim.plant import DEFAULT_SUBSTEPS, Friction

__all__ = ["INTEGRATORS", "MujocoPlant"]

INTEGRATORS = {"RK4": "mjINT_RK4", "Euler": "mjINT_EULER", "implicit": "mjINT_IMPLICIT",
               "implicitfast": "mjINT_IMPLICITFAST"}
"""MuJoCo integrators by the name the plant takes."""


class MujocoPlant:
    """The true robot, simulated by MuJoCo.

    Args:
        robot: The robot; its URDF text (joints locked) is compiled by MuJoCo, its model gives
            gravity and the joint limits.
        mismatch: Plant-model mismatch: a :class:`~ocr.sim.mismatch.Mismatch` applied to
            ``robot.model``, or a Pinocchio model whose inertias the plant takes (e.g. from
            :func:`~ocr.sim.mismatch.scale_masses`); None: MuJoCo's reading of the URDF. The
            controller's model is never touched.
        substeps: MuJoCo steps per control period (timestep ``dt / substeps``).
        friction: Joint friction, or None.
        joint_limits: Enforce the position limits as MuJoCo constraints.
        urdf_damping: Apply the URDF's ``<dynamics damping>`` [N m s/rad] (Pinocchio's
            ``model.damping``).
        integrator: ``"RK4"``, ``"Euler"``, ``"implicit"`` or ``"implicitfast"``.

    Attributes:
        model: Pinocchio model of the plant (mismatch applied), for the logged task positions.
        substeps: MuJoCo steps per control period.
        mj_model: The ``mujoco.MjModel``.
        mj_data: Its ``mujoco.MjData``.
        state_map: The :class:`~ocr.sim.mujoco_model.StateMap` between the engines' states.

    Raises:
        ConfigError: MuJoCo is not installed, or an option is invalid.
        URDFError: MuJoCo cannot compile the URDF.
    """

    def __init__(self, robot: RobotModel, *, mismatch: Mismatch | pin.Model | None = None,
                 substeps: int = DEFAULT_SUBSTEPS, friction: Friction | None = None,
                 joint_limits: bool = True, urdf_damping: bool = False,
                 integrator: str = "RK4") -> None:
        mujoco = import_mujoco()
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ConfigError(f"plant substeps must be an integer >= 1, got {substeps!r}")
        if integrator not in INTEGRATORS:
            raise ConfigError(f"MuJoCo integrator {integrator!r} is unknown; choose "
                              f"{', '.join(INTEGRATORS)}")
        if isinstance(mismatch, Mismatch):
            model = mismatch.apply(robot.model) if mismatch.active else None
        elif mismatch is None or isinstance(mismatch, pin.Model):
            model = mismatch
        else:
            raise ConfigError(f"mismatch must be a Mismatch or a pinocchio Model, got "
                              f"{type(mismatch).__name__}")
        self.model = robot.model if model is None else model
        self.data = self.model.createData()
        self.substeps = int(substeps)
        self.friction = friction if friction is not None and friction.active else None
        n = self.model.nv
        damping = np.array(self.model.damping, dtype=float) if urdf_damping else np.zeros(n)
        if self.friction is not None:
            damping = damping + np.broadcast_to(np.asarray(self.friction.viscous, float), (n,))
        self.mj_model, self.state_map = build_mujoco_model(
            robot, model, joint_limits=joint_limits, damping=damping)
        self.mj_model.opt.integrator = int(getattr(mujoco.mjtIntegrator, INTEGRATORS[integrator]))
        self.mj_data = mujoco.MjData(self.mj_model)
        self._mj_step = mujoco.mj_step
        self._bad = [int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
                     int(mujoco.mjtWarning.mjWARN_BADQVEL)]
        coulomb = None if self.friction is None else np.asarray(self.friction.coulomb, float)
        self._coulomb = None if coulomb is None or not np.any(coulomb) else \
            self.state_map.torque_to_mujoco(np.broadcast_to(coulomb, (n,)).copy())

    def _warnings(self) -> int:
        return sum(int(self.mj_data.warning[i].number) for i in self._bad)

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float
             ) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] with τ [N m] held.

        Args:
            q: Configuration (Pinocchio convention), of shape (nq,).
            v: Joint velocity [rad/s], of shape (n,).
            tau: Joint torque [N m], of shape (n,).
            dt: Control period [s].

        Returns:
            ``(q, v)`` at ``t + dt``, in Pinocchio's convention.

        Raises:
            DivergenceError: MuJoCo found a non-finite or runaway state (it would otherwise
                reset the simulation silently).
        """
        m, d, smap = self.mj_model, self.mj_data, self.state_map
        if not np.isfinite(np.sum(tau)):
            raise DivergenceError(f"non-finite torque {np.asarray(tau)} sent to the plant")
        m.opt.timestep = dt / self.substeps
        d.qpos[:], d.qvel[:] = smap.to_mujoco(q, v)
        applied = smap.torque_to_mujoco(tau)
        before = self._warnings()
        coulomb, eps = self._coulomb, None if self.friction is None else self.friction.v_eps
        for _ in range(self.substeps):
            if coulomb is None:
                d.qfrc_applied[:] = applied
            else:
                d.qfrc_applied[:] = applied - coulomb * np.tanh(d.qvel / eps)
            self._mj_step(m, d)
        if self._warnings() != before:
            raise DivergenceError("MuJoCo found a non-finite acceleration or state; lower the "
                                  "gains, the sample time or raise the substeps")
        return smap.from_mujoco(d.qpos, d.qvel)

    def limit_softness(self, acceleration: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """How far [rad or m] a joint limit lets its joint through, per joint.

        MuJoCo's limits are soft: past a limit by r, a joint whose unconstrained acceleration
        (``mj_data.qacc_smooth``) pushes into it at ``a`` and that enters it at speed ``v``
        follows ``r'' + d b r' + d k r = (1 - d) a``, with ``k = 1 / (d_max τ ζ)²`` and
        ``b = 2 / (d_max τ)`` from the joint's ``solref = (τ, ζ)`` and ``solimp``
        (``d = d_max`` beyond its width w). Hence, for one active constraint,
        ``r <= w + (1 - d) a / (d k) + v / (e sqrt(d k))`` (the static sag plus the impact
        overshoot of the near-critically damped contact); other active limits couple through
        M⁻¹ and can exceed it slightly.

        Args:
            acceleration: Largest unconstrained acceleration into the limit [rad/s²], (n,).
            velocity: Largest speed at which the joint enters its limit [rad/s], (n,).

        Returns:
            The bound r of shape (n,), in Pinocchio's joint order.
        """
        ref = self.mj_model.jnt_solref[self.state_map.joint_ids]
        imp = self.mj_model.jnt_solimp[self.state_map.joint_ids]
        d, width = imp[:, 1], imp[:, 2]
        k = 1.0 / (d * ref[:, 0] * ref[:, 1]) ** 2
        return (width + (1.0 - d) * np.abs(acceleration) / (d * k)
                + np.abs(velocity) / (np.e * np.sqrt(d * k)))

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic plus potential energy [J] of the plant model (Pinocchio)."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, v)
        return float(kinetic + pin.computePotentialEnergy(self.model, self.data, q))
