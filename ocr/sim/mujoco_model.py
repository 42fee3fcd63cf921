"""URDF → MuJoCo: a dynamics-only MuJoCo model of a :class:`~ocr.robots.model.RobotModel`.

The model is compiled from the robot's own URDF text (joints already locked by
:func:`ocr.robots.urdf_edit.lock_joints`, so locked joints are fixed), by MuJoCo's URDF parser,
so that its kinematics and inertias are an independent reading of the file. The text is edited
first:

- ``<visual>`` and ``<collision>`` are removed: the plant has no contacts and dynamics need no
  meshes (no ``package://`` lookup, no mesh decoding);
- ``<limit>`` and ``<dynamics>`` are removed and revolute joints become continuous, so MuJoCo
  reads neither limits, URDF damping nor ``friction`` (which it would turn into frictionloss);
  the plant sets them afterwards from the Pinocchio model (one source of truth, including the
  registry's limit overrides);
- a ``<compiler>`` block fixes the options that would change the dynamics: ``balanceinertia``
  off (an invalid inertia is an error, never silently changed), ``inertiafromgeom`` off,
  ``boundmass``/``boundinertia`` 0, ``fusestatic`` on (links on fixed joints merge into their
  parent, as Pinocchio's bodies do), ``angle`` radian.

Armature and frictionloss stay 0; contacts are disabled. Gravity comes from the Pinocchio model.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin

from ocr.exceptions import ConfigError, URDFError
from ocr.robots.model import RobotModel

__all__ = ["INSTALL_HINT", "StateMap", "build_mujoco_model", "import_mujoco", "mujoco_available",
           "mujoco_urdf_text", "set_inertias"]

INSTALL_HINT = 'MuJoCo is not installed; install it with `pip install "ocr-control[mujoco]"`'
"""The one-line message of the error raised when ``mujoco`` cannot be imported."""

_NO_LIMIT = 1e10  # |limit| at or above which a joint counts as unbounded (Pinocchio's "none")

_COMPILER = {"angle": "radian", "balanceinertia": "false", "inertiafromgeom": "false",
             "boundmass": "0", "boundinertia": "0", "fusestatic": "true",
             "discardvisual": "true", "strippath": "false"}


def import_mujoco() -> ModuleType:
    """The ``mujoco`` module, imported on first use.

    Raises:
        ConfigError: MuJoCo is not installed (the message says how to install it).
    """
    try:
        import mujoco
    except ImportError:
        raise ConfigError(INSTALL_HINT) from None
    return mujoco


def mujoco_available() -> bool:
    """Whether ``mujoco`` can be imported (the optional extra is installed)."""
    try:
        import_mujoco()
    except ConfigError:
        return False
    return True


def mujoco_urdf_text(urdf_text: str) -> str:
    """The URDF text MuJoCo compiles: dynamics only, no limits, damping or geometry.

    Args:
        urdf_text: URDF document (joints locked as wanted).

    Returns:
        The edited document with a ``<mujoco><compiler .../></mujoco>`` block.
    """
    root = SafeET.fromstring(urdf_text)
    for element in root.iter():
        for tag in ("visual", "collision", "limit", "dynamics", "mimic", "safety_controller",
                    "calibration"):
            for child in element.findall(tag):
                element.remove(child)
        if element.tag == "joint" and element.get("type") == "revolute":
            element.set("type", "continuous")
    for old in root.findall("mujoco"):
        root.remove(old)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", _COMPILER)
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True)
class StateMap:
    """Pinocchio (q, v) ↔ MuJoCo (qpos, qvel), joint by joint (matched by name).

    Continuous joints are (cos θ, sin θ) in Pinocchio and the angle θ in MuJoCo.

    Attributes:
        pin_q: Pinocchio configuration index of each 1-dof joint, of shape (n,).
        pin_v: Pinocchio velocity index, of shape (n,).
        mj_q: MuJoCo qpos address, of shape (n,).
        mj_v: MuJoCo dof address, of shape (n,).
        circle: Whether the joint is continuous (nq = 2 in Pinocchio), boolean of shape (n,).
        joint_ids: MuJoCo joint id of each Pinocchio joint, of shape (n,).
        nq: Pinocchio nq.
        identity: Same layout in both engines and no continuous joint (copies suffice).
    """

    pin_q: np.ndarray
    pin_v: np.ndarray
    mj_q: np.ndarray
    mj_v: np.ndarray
    circle: np.ndarray
    joint_ids: np.ndarray
    nq: int
    identity: bool

    @classmethod
    def build(cls, model: pin.Model, mj_model: Any) -> StateMap:
        """Match the joints of a Pinocchio model and of its MuJoCo compilation by name.

        Raises:
            URDFError: a Pinocchio joint has no MuJoCo counterpart, or the sizes differ.
        """
        mujoco = import_mujoco()
        rows = []
        for j in range(1, model.njoints):
            jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, model.names[j])
            if jid < 0:
                raise URDFError(f"joint {model.names[j]!r} is missing from the MuJoCo model")
            joint = model.joints[j]
            rows.append((joint.idx_q, joint.idx_v, mj_model.jnt_qposadr[jid],
                         mj_model.jnt_dofadr[jid], joint.nq == 2, jid))
        if len(rows) != mj_model.nv or mj_model.nq != mj_model.nv:
            raise URDFError(f"MuJoCo model has {mj_model.nv} dof, Pinocchio {model.nv}")
        pin_q, pin_v, mj_q, mj_v, circle, ids = (np.array(c) for c in zip(*rows, strict=True))
        n = len(rows)
        identity = bool(model.nq == n and not circle.any() and
                        all(np.array_equal(a, np.arange(n)) for a in (pin_q, pin_v, mj_q, mj_v)))
        return cls(pin_q, pin_v, mj_q, mj_v, circle.astype(bool), ids, model.nq, identity)

    def to_mujoco(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo ``(qpos, qvel)`` of a Pinocchio state (q of shape (nq,), v of shape (n,))."""
        if self.identity:
            return np.array(q, dtype=float), np.array(v, dtype=float)
        qpos, qvel = np.empty(len(self.mj_q)), np.empty(len(self.mj_v))
        c, s = q[self.pin_q], q[np.minimum(self.pin_q + 1, self.nq - 1)]
        qpos[self.mj_q] = np.where(self.circle, np.arctan2(s, c), c)
        qvel[self.mj_v] = v[self.pin_v]
        return qpos, qvel

    def from_mujoco(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio ``(q, v)`` of a MuJoCo state."""
        if self.identity:
            return np.array(qpos, dtype=float), np.array(qvel, dtype=float)
        q, v = np.empty(self.nq), np.empty(len(self.pin_v))
        angle = qpos[self.mj_q]
        q[self.pin_q] = np.where(self.circle, np.cos(angle), angle)
        q[self.pin_q[self.circle] + 1] = np.sin(angle[self.circle])
        v[self.pin_v] = qvel[self.mj_v]
        return q, v

    def torque_to_mujoco(self, tau: np.ndarray) -> np.ndarray:
        """A joint-space vector (torque, damping, ...) of shape (n,) in MuJoCo dof order."""
        if self.identity:
            return np.array(tau, dtype=float)
        out = np.empty(len(self.mj_v))
        out[self.mj_v] = tau[self.pin_v]
        return out

    def matrix_from_mujoco(self, matrix: np.ndarray) -> np.ndarray:
        """An (n, n) joint-space matrix of MuJoCo's dof order in Pinocchio's order."""
        out = np.empty_like(matrix)
        out[np.ix_(self.pin_v, self.pin_v)] = matrix[np.ix_(self.mj_v, self.mj_v)]
        return out


def set_inertias(mj_model: Any, state_map: StateMap, model: pin.Model) -> None:
    """Overwrite the MuJoCo bodies' mass, centre of mass and inertia by a Pinocchio model's.

    Used to give the MuJoCo plant a perturbed model (:class:`ocr.sim.mismatch.Mismatch`):
    Pinocchio's body of joint j (its link plus the links fixed to it) is MuJoCo's fused body of
    the same joint, both in the joint's frame.

    Args:
        mj_model: The ``mujoco.MjModel`` (edited in place).
        state_map: Its joint map to ``model``.
        model: Pinocchio model with the same joints.
    """
    mujoco = import_mujoco()
    for k, j in enumerate(range(1, model.njoints)):
        body = mj_model.jnt_bodyid[state_map.joint_ids[k]]
        inertia = model.inertias[j]
        moments, axes = np.linalg.eigh(np.array(inertia.inertia))
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, axes.reshape(-1))
        mj_model.body_mass[body] = inertia.mass
        mj_model.body_ipos[body] = np.array(inertia.lever)
        mj_model.body_iquat[body] = quat
        mj_model.body_inertia[body] = moments
    mujoco.mj_setConst(mj_model, mujoco.MjData(mj_model))


def build_mujoco_model(robot: RobotModel, model: pin.Model | None = None, *,
                       joint_limits: bool = True, damping: np.ndarray | None = None
                       ) -> tuple[Any, StateMap]:
    """Compile the MuJoCo model of a robot and map its state to Pinocchio's.

    Args:
        robot: The robot; its ``urdf_text`` is compiled and its model's gravity and position
            limits are used.
        model: Pinocchio model whose inertias the MuJoCo bodies take (e.g. a perturbed plant
            model); None keeps MuJoCo's own reading of the URDF inertias.
        joint_limits: Enforce the model's position limits as MuJoCo joint-limit constraints
            (continuous joints have none).
        damping: Viscous joint damping [N m s/rad] of shape (n,) in Pinocchio order, or None.

    Returns:
        ``(mj_model, state_map)``.

    Raises:
        ConfigError: MuJoCo is not installed.
        URDFError: MuJoCo cannot compile the URDF (e.g. an inertia violating A + B >= C).
    """
    mujoco = import_mujoco()
    if damping is not None and np.any(np.asarray(damping) < 0):
        raise ConfigError("joint damping must be >= 0")
    try:
        mj_model = mujoco.MjModel.from_xml_string(mujoco_urdf_text(robot.urdf_text))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise URDFError(f"{robot.name}: MuJoCo could not compile the URDF ({first})") from None
    pin_model = robot.model if model is None else model
    state_map = StateMap.build(pin_model, mj_model)
    if model is not None:
        set_inertias(mj_model, state_map, model)
    mj_model.opt.gravity[:] = np.array(pin_model.gravity.linear)
    mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    mj_model.dof_armature[:] = 0.0
    mj_model.dof_frictionloss[:] = 0.0
    mj_model.dof_damping[:] = 0.0 if damping is None else state_map.torque_to_mujoco(damping)
    for k, j in enumerate(range(1, pin_model.njoints)):
        jid = state_map.joint_ids[k]
        lower = pin_model.lowerPositionLimit[pin_model.joints[j].idx_q]
        upper = pin_model.upperPositionLimit[pin_model.joints[j].idx_q]
        bounded = (joint_limits and not state_map.circle[k] and lower < upper
                   and max(abs(lower), abs(upper)) < _NO_LIMIT)
        mj_model.jnt_limited[jid] = bool(bounded)
        mj_model.jnt_range[jid] = (lower, upper) if bounded else (0.0, 0.0)
    return mj_model, state_map
