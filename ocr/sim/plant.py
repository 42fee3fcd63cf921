"""The simulated robot: Pinocchio forward dynamics (ABA) integrated with fixed-step RK4.

The controller's torque is held over each control period (zero-order hold) and the plant takes
``substeps`` RK4 steps per period. Friction acts inside the integration; measurement effects
(encoder quantisation, noise) act on what the controller is shown, never on the true state.

The plant has a compiled period (:mod:`ocr.backend`): the ``substeps`` RK4 steps in one C++
call, with the Python RK4's arithmetic, in its order, friction and end stops included (they agree
with Python's to rounding: C++'s ``tanh`` is not numpy's). An extension built before friction
was compiled runs such a plant in Python (``backend_note`` says so).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ocr.backend import loaded_module, resolve
from ocr.exceptions import ConfigError
from ocr.robots.dynamics import RK4, forward_dynamics

__all__ = ["DEFAULT_SUBSTEPS", "Encoder", "Friction", "JointLimits", "Plant"]

DEFAULT_SUBSTEPS = 4
"""RK4 steps of the plant per control period, unless a configuration says otherwise."""


@dataclass(frozen=True)
class Friction:
    """Joint friction τ_f = -viscous ⊙ v - coulomb ⊙ tanh(v / v_eps).

    Attributes:
        viscous: Viscous coefficient [N m s/rad], scalar or (n,).
        coulomb: Coulomb level [N m], scalar or (n,); smoothed by tanh below ``v_eps``.
        v_eps: Smoothing velocity of the Coulomb term [rad/s].
        effort_share: If positive, each joint's Coulomb level is at most this share of its
            effort limit [N m per N m] and its viscous coefficient at most this share per rad/s
            [N m s/rad per N m] (:meth:`for_efforts`). One absolute level does not fit arms
            whose efforts span 0.007-60 N m: 0.02 N m of Coulomb friction is 0.03 % of a panda
            shoulder's effort and three times a 0.007 N m wrist's, which then cannot move.
    """

    viscous: float | tuple[float, ...] = 0.0
    coulomb: float | tuple[float, ...] = 0.0
    v_eps: float = 1e-3
    effort_share: float = 0.0

    def __post_init__(self) -> None:
        if np.any(np.asarray(self.viscous) < 0) or np.any(np.asarray(self.coulomb) < 0):
            raise ConfigError("friction coefficients must be >= 0")
        if not self.v_eps > 0:
            raise ConfigError("friction v_eps must be > 0")
        if not (np.isfinite(self.effort_share) and self.effort_share >= 0):
            raise ConfigError(f"friction effort_share must be >= 0, got {self.effort_share}")

    def for_efforts(self, effort: np.ndarray) -> Friction:
        """The friction with ``effort_share`` applied to the joints' effort limits [N m], of
        shape (n,) (itself when the share is zero)."""
        if not self.effort_share > 0:
            return self
        cap = self.effort_share * np.asarray(effort, dtype=float)
        n = cap.shape[0]
        viscous = np.minimum(np.broadcast_to(np.asarray(self.viscous, float), (n,)), cap)
        coulomb = np.minimum(np.broadcast_to(np.asarray(self.coulomb, float), (n,)), cap)
        return Friction(tuple(viscous.tolist()), tuple(coulomb.tolist()), self.v_eps)

    @property
    def active(self) -> bool:
        """Whether any coefficient is non-zero."""
        return bool(np.any(np.asarray(self.viscous)) or np.any(np.asarray(self.coulomb)))

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction torque [N m] at joint velocity v."""
        return -np.asarray(self.viscous) * v - np.asarray(self.coulomb) * np.tanh(v / self.v_eps)


@dataclass(frozen=True)
class JointLimits:
    """Joint end stops: a spring-damper that acts only beyond a joint's position limits.

    τ_i = -stiffness (q_i - upper_i) - damping v_i beyond the upper limit, and likewise below
    the lower one; continuous joints have no stops. Off by default: the paper's arm and the
    controllers never need it, but an arm that folds under gravity otherwise passes through its
    limits silently.

    Attributes:
        stiffness: Stop stiffness [N m/rad], scalar.
        damping: Stop damping [N m s/rad], scalar.
    """

    stiffness: float = 1000.0
    damping: float = 10.0

    def __post_init__(self) -> None:
        if not (self.stiffness > 0 and self.damping >= 0):
            raise ConfigError("joint_limits needs stiffness > 0 and damping >= 0")

    def stops(self, model: pin.Model
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The bounded joints of a model: (configuration indices, velocity indices, lower and
        upper limits), each of shape (b,), or None when it has none (continuous joints have no
        stops)."""
        bounded = [j for j in range(1, model.njoints)
                   if model.joints[j].nq == model.joints[j].nv]
        if not bounded:
            return None
        iq = np.array([model.joints[j].idx_q for j in bounded], dtype=np.int64)
        iv = np.array([model.joints[j].idx_v for j in bounded], dtype=np.int64)
        return iq, iv, model.lowerPositionLimit[iq].copy(), model.upperPositionLimit[iq].copy()

    def torque_function(self, model: pin.Model
                        ) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
        """``τ(q, v)`` of the stops for a model, or None when it has no bounded joint."""
        stops = self.stops(model)
        if stops is None:
            return None
        iq, iv, lower, upper = stops
        k, d, n = self.stiffness, self.damping, model.nv

        def torque(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            qs, vs = q[iq], v[iv]
            over, under = qs > upper, qs < lower
            out = np.zeros(n)
            out[iv] = np.where(over, -k * (qs - upper) - d * vs, 0.0) + \
                np.where(under, -k * (qs - lower) - d * vs, 0.0)
            return out

        return torque


@dataclass(frozen=True)
class Encoder:
    """What the controller measures.

    Attributes:
        counts_per_rev: Encoder counts per joint revolution (0: exact). The paper's
            500-pulse encoders behind 159:1 gears give 500 x 4 (quadrature) x 159 per joint turn.
        position_noise: Std of white noise on q [rad].
        velocity_noise: Std of white noise on v [rad/s].
        velocity_from_positions: Estimate v by differencing measured positions over one period
            (as a real drive does) instead of measuring it.
    """

    counts_per_rev: float = 0.0
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    velocity_from_positions: bool = False

    def __post_init__(self) -> None:
        for name in ("counts_per_rev", "position_noise", "velocity_noise"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ConfigError(f"encoder {name} = {value!r} must be a number >= 0 "
                                  "(0: exact)")

    @property
    def exact(self) -> bool:
        """Whether measurements equal the true state."""
        return not (self.counts_per_rev or self.position_noise or self.velocity_noise
                    or self.velocity_from_positions)


class Plant:
    """The true robot.

    Args:
        model: Plant model (may differ from the controller's).
        substeps: RK4 steps per control period.
        friction: Joint friction, or None.
        joint_limits: End stops at the model's position limits, or None (joints pass through
            their limits).
        urdf_damping: Add the URDF's ``<dynamics damping>`` (``model.damping``) [N m s/rad]
            as viscous friction, as MuJoCo does (:class:`ocr.sim.mujoco_plant.MujocoPlant`);
            off by default (Pinocchio's ABA ignores it), and results are then unchanged.
        backend: ``"auto"`` (the compiled period when it is available), ``"python"`` or
            ``"compiled"`` (a :class:`~ocr.exceptions.BackendError` when it is unavailable);
            ``OCR_BACKEND`` in the environment overrides it.

    Attributes:
        backend: The backend that runs :meth:`step`, ``"compiled"`` or ``"python"``.
        backend_note: Why a compiled request runs in Python, or empty.
    """

    def __init__(self, model: pin.Model, substeps: int = DEFAULT_SUBSTEPS,
                 friction: Friction | None = None, joint_limits: JointLimits | None = None,
                 urdf_damping: bool = False, backend: str = "auto") -> None:
        if substeps < 1:
            raise ConfigError(f"plant substeps must be >= 1, got {substeps}")
        self.model = model
        self.data = model.createData()
        self.substeps = int(substeps)
        if urdf_damping and np.any(np.asarray(model.damping)):
            viscous = np.asarray(model.damping, dtype=float)
            if friction is not None:
                viscous = viscous + np.asarray(friction.viscous, dtype=float)
                friction = Friction(tuple(viscous), friction.coulomb, friction.v_eps)
            else:
                friction = Friction(viscous=tuple(viscous))
        self.friction = friction if friction is not None and friction.active else None
        if self.friction is not None:
            for name in ("viscous", "coulomb"):
                size = np.size(getattr(self.friction, name))
                if size not in (1, model.nv):
                    raise ConfigError(f"friction {name} has {size} values for {model.nv} "
                                      f"joints: give one value or one per joint")
        self.joint_limits = joint_limits
        self._stops = None if joint_limits is None else joint_limits.torque_function(model)
        self._rk4 = RK4(model)
        self._backend_arg = backend
        self._attach_backend()

    def _attach_backend(self) -> None:
        """Choose the backend of :meth:`step` and build the compiled period if it is that."""
        self.backend, self.backend_note, self._native = resolve(self._backend_arg), "", None
        if self.backend != "compiled":
            return
        module = loaded_module()
        extras = (self.friction is not None or self._stops is not None)
        if extras and not hasattr(module.PlantRK4, "set_friction"):
            self.backend = "python"
            self.backend_note = ("friction and end stops need a newer extension (rebuild it): "
                                 "Python plant")
            return
        native = module.PlantRK4(self.model, self.substeps)
        n = self.model.nv
        if self.friction is not None:
            f = self.friction
            native.set_friction(np.broadcast_to(np.asarray(f.viscous, float), (n,)).copy(),
                                np.broadcast_to(np.asarray(f.coulomb, float), (n,)).copy(),
                                float(f.v_eps))
        if self._stops is not None and self.joint_limits is not None:
            stops = self.joint_limits.stops(self.model)
            assert stops is not None
            native.set_stops(*stops, float(self.joint_limits.stiffness),
                             float(self.joint_limits.damping))
        self._native = native
        self._q_out, self._v_out = np.zeros(self.model.nq), np.zeros(n)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_native"] = None  # rebuilt on unpickling (it holds a pointer to the model)
        state["_stops"] = None  # a closure: rebuilt from joint_limits
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        limits = state.get("joint_limits")
        self._stops = None if limits is None else limits.torque_function(self.model)
        if state.get("backend") == "compiled":
            self._attach_backend()

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float
             ) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` with τ held [N m]."""
        native = self._native
        if native is not None:
            q_out, v_out = self._q_out, self._v_out
            native.step(q, v, tau, dt, q_out, v_out)
            return q_out.copy(), v_out.copy()
        friction, stops = self.friction, self._stops
        if stops is None:
            extra = None if friction is None else (lambda _q, vv: friction.torque(vv))
        elif friction is None:
            extra = stops
        else:
            def extra(qq, vv):
                return friction.torque(vv) + stops(qq, vv)
        rk4 = self._rk4
        rk4.load(q, v)
        rk4.step(forward_dynamics(self.model, self.data, tau, extra), dt, self.substeps)
        return rk4.q, rk4.v

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic plus potential energy [J]."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, v)
        return float(kinetic + pin.computePotentialEnergy(self.model, self.data, q))
