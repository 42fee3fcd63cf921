"""A second parser's opinion: forward kinematics from yourdfpy against Pinocchio's.

Two independent URDF parsers that agree on where the end-effector frame is, at random
configurations, rule out a whole class of silent parsing differences (axis conventions, rpy
order, fixed-joint merging, joint locking). Used by ``ocr verify``.

Both parsers are given the same model: ocr moves a ``<mimic>`` joint independently (and warns,
:func:`ocr.robots.urdf_limits.warn_mimic`), while yourdfpy couples it to its leader, so the
``<mimic>`` elements are removed from the text yourdfpy reads (baxter's finger tips were 1.59 m
apart before: random finger strokes on one side, the leader's on the other).
"""

from __future__ import annotations

import io

import numpy as np
import pinocchio as pin

from ocr.checks.kinematics import Check
from ocr.kinematics.task import TaskKinematics
from ocr.robots.model import RobotModel

__all__ = ["crosscheck_forward_kinematics"]


def crosscheck_forward_kinematics(robot: RobotModel, samples: int = 5, seed: int = 0,
                                  tolerance: float = 1e-9) -> Check | None:
    """Largest distance [m] between the frame positions of Pinocchio and yourdfpy.

    Returns:
        The check, or None when the frame is not a URDF link (e.g. a frame added by the
        registry), which yourdfpy cannot place, or when yourdfpy cannot read the file.
    """
    import yourdfpy

    frame = robot.model.frames[robot.frame_id]
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(_without_mimic(robot.urdf_text).encode("utf-8")),
                                  load_meshes=False, build_collision_scene_graph=False,
                                  load_collision_meshes=False)
    except Exception:  # noqa: BLE001 - a second parser that cannot read the file has no opinion
        return None
    if robot.frame not in urdf.link_map or frame.type not in (pin.FrameType.BODY,
                                                              pin.FrameType.FIXED_JOINT):
        return None
    kin = TaskKinematics(robot)
    rng = np.random.default_rng(seed)
    model = robot.model
    worst = 0.0
    for _ in range(samples):
        q = robot.random_configuration(rng)
        angles = pin.difference(model, pin.neutral(model), q)
        cfg = {model.names[j]: angles[model.idx_vs[j]] for j in range(1, model.njoints)}
        urdf.update_cfg([cfg[name] for name in urdf.actuated_joint_names])
        theirs = urdf.get_transform(frame_to=robot.frame, frame_from=urdf.base_link)[:3, 3]
        worst = max(worst, float(np.max(np.abs(theirs - kin.full_position(q)))))
    return Check("frame position vs yourdfpy [m]", worst, worst, tolerance)


def _without_mimic(urdf_text: str) -> str:
    """The URDF text with its ``<mimic>`` elements removed (each joint then moves alone, as in
    ocr's model); unchanged when it has none or does not parse."""
    if "mimic" not in urdf_text:
        return urdf_text
    import xml.etree.ElementTree as ET

    import defusedxml.ElementTree as SafeET

    try:
        root = SafeET.fromstring(urdf_text)
    except (ET.ParseError, ValueError):
        return urdf_text
    for joint in root.iter("joint"):
        for mimic in joint.findall("mimic"):
            joint.remove(mimic)
    return ET.tostring(root, encoding="unicode")
