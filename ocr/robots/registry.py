"""Registry of built-in robots, each with defaults that make a Cartesian tracking task work.

The registry is a dictionary of frozen :class:`RobotSpec` records. Bundled arms live in the
project's ``robots/`` folder; the others are the fixed-base arms of example-robot-data, located
through its Python loader (``example_robot_data``), which ships with the package and needs no
network.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from ocr.exceptions import UnknownRobotError
from ocr.keys import suggest

__all__ = ["GENERATED", "RANDOM", "ROBOTS", "RobotSpec", "bundled_robots_dir", "get_spec",
           "is_urdf_path", "resolve_urdf_path"]

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class RobotSpec:
    """A built-in robot and the defaults of its Cartesian task.

    Attributes:
        name: Registry name, as typed on the command line.
        description: One line for ``ocr robots``.
        source: ``"bundled"`` (a file in ``robots/``), ``"example-robot-data"``,
            ``"generated"`` (a ``planar-N`` arm, made in memory) or ``"random"`` (a
            ``random-SEED`` arm, drawn in memory).
        urdf: Bundled file name, the example-robot-data robot name (or loader class name), the
            number of links of a generated arm, or the seed of a random arm.
        frame: Default end-effector frame.
        axes: Default task axes, a subset of ``"xyz"``.
        home: Home joint coordinates in the tangent space after locking [rad or m], one per
            velocity coordinate; continuous joints take an angle.
        lock: Joints to lock, with the value [rad or m] they are locked at.
        effort: Torque bound [N m] replacing the URDF's when the URDF gives none (0).
        tip: Extra frame ``(name, parent frame, xyz offset [m])`` added to the model, for arms
            whose URDF has no frame at the end of the last link.
        limits: Replace the URDF joint limits by ``(lower, upper)`` [rad] on every joint, for
            URDFs whose limits are placeholders.
    """

    name: str
    description: str
    source: str
    urdf: str
    frame: str
    axes: str
    home: tuple[float, ...]
    lock: tuple[tuple[str, float], ...] = ()
    effort: float | None = None
    tip: tuple[str, str, tuple[float, float, float]] | None = None
    limits: tuple[float, float] | None = field(default=None)

    @property
    def dof(self) -> int:
        """Number of actuated joints after locking."""
        return len(self.home)


def _erd(name, description, urdf, frame, axes, home, **kwargs) -> RobotSpec:
    return RobotSpec(name, description, "example-robot-data", urdf, frame, axes, tuple(home),
                     **kwargs)


_SPECS = (
    RobotSpec("paper-arm", "the paper's 2-dof planar arm (Table 2), vertical x-z plane",
              "bundled", "paper_arm.urdf", "tip", "xz", (-60 * _DEG, 90 * _DEG)),
    RobotSpec("planar-3dof", "redundant 3-dof planar arm of the paper's size, x-z plane",
              "bundled", "planar_3dof.urdf", "tip", "xz",
              (-60 * _DEG, 60 * _DEG, 45 * _DEG)),
    _erd("panda", "Franka Emika Panda, 7 dof, fingers locked", "panda", "panda_hand_tcp", "xyz",
         (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
         lock=(("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0))),
    # example-robot-data 5.0 maps "ur3" to its UR5 loader; name the UR3 loader directly.
    _erd("ur3", "Universal Robots UR3, 6 dof", "UR3Loader", "tool0", "xyz",
         (0.0, -1.2, 1.5, -1.9, -1.57, 0.0)),
    _erd("ur5", "Universal Robots UR5, 6 dof", "ur5", "tool0", "xyz",
         (0.0, -1.2, 1.5, -1.9, -1.57, 0.0)),
    _erd("ur10", "Universal Robots UR10, 6 dof", "ur10", "tool0", "xyz",
         (0.0, -1.2, 1.5, -1.9, -1.57, 0.0)),
    _erd("kinova", "Kinova Jaco2 j2s6s200, 6 dof, 3 continuous joints (nq != nv)", "kinova",
         "j2s6s200_end_effector", "xyz", (0.0, 2.9, 1.3, 0.0, 2.5, 0.0)),
    _erd("z1", "Unitree Z1, 6 dof, gripper locked", "z1", "gripperStator", "xyz",
         (0.0, 1.0, -1.2, 0.3, 0.0, 0.0), lock=(("jointGripper", 0.0),)),
    _erd("so100", "SO-100 arm, 5 dof, fixed base, jaw locked", "so100", "gripper", "xyz",
         (0.0, 1.2, -1.2, 0.3, 0.0), lock=(("gripper", 0.0),)),
    _erd("xarm7", "UFactory xArm7, 7 dof", "xarm7", "link_eef", "xyz",
         (0.0, -0.3, 0.0, 0.8, 0.0, 1.1, 0.0)),
    _erd("talos_arm", "TALOS left arm, 6 dof, gripper locked", "talos_arm",
         "gripper_left_base_link", "xyz", (0.4, 0.3, -1.2, 0.0, 0.0, 0.0),
         lock=(("gripper_left_joint", 0.0),)),
    _erd("double_pendulum", "example-robot-data double pendulum, 2 dof, y-z plane",
         "double_pendulum", "tip", "yz", (2.6, 0.6), effort=2.0,
         tip=("tip", "link2", (0.0, 0.0, 0.2)), limits=(-math.pi, math.pi)),
)

ROBOTS: dict[str, RobotSpec] = {spec.name: spec for spec in _SPECS}
"""Built-in robots by name."""


GENERATED = re.compile(r"planar-(\d+)")
"""Names of generated n-link planar arms (``planar-7``): uniform bars of the paper arm's total
length and mass (:func:`ocr.robots.planar.uniform_planar_links`), for scaling studies."""


def _generated_spec(name: str) -> RobotSpec | None:
    match = GENERATED.fullmatch(name)
    if match is None or not 1 <= int(match.group(1)) <= 200:
        return None
    n = int(match.group(1))
    # Curled like the paper arm's home: -60 degrees, then 90 degrees spread over the others.
    home = (-60 * _DEG,) + (90 * _DEG / (n - 1),) * (n - 1) if n > 1 else (-60 * _DEG,)
    return RobotSpec(name, f"generated {n}-link planar arm, x-z plane", "generated", str(n),
                     "tip", "xz" if n >= 2 else "x", home)


RANDOM = re.compile(r"random-(0|[1-9][0-9]{0,5})(-zero)?")
"""Names of random arms (``random-17``, home bent; ``random-17-zero``, home q = 0), seeds 0 to
999999: :func:`ocr.robots.random_arm.random_arm`."""


def _random_spec(name: str) -> RobotSpec | None:
    match = RANDOM.fullmatch(name)
    if match is None:
        return None
    from ocr.robots.random_arm import random_arm  # draws and sizes the arm (cached)

    arm = random_arm(int(match.group(1)))
    zero = match.group(2) is not None
    home = (0.0,) * arm.dof if zero else arm.home
    description = arm.description + ("; home q = 0" if zero else "; home bent")
    return RobotSpec(name, description, "random", str(arm.seed), "tool", "xyz", home)


def get_spec(name: str) -> RobotSpec:
    """Look up a built-in robot (or a generated ``planar-N`` or ``random-SEED`` arm).

    Raises:
        UnknownRobotError: the name is not registered; the message lists the close ones.
    """
    try:
        return ROBOTS[name]
    except KeyError:
        generated = _generated_spec(name) or _random_spec(name)
        if generated is not None:
            return generated
        hint = suggest(name, ROBOTS, n=3, cutoff=0.4, fallback="run `ocr robots` for the list")
        if name.startswith("random"):
            hint = "random arms are random-SEED or random-SEED-zero with 0 <= SEED < 1000000"
        raise UnknownRobotError(
            f"unknown robot {name!r}: not a built-in name nor an existing URDF file; {hint}"
        ) from None


def is_urdf_path(ref: str | Path) -> bool:
    """Whether a robot reference names a file rather than a built-in robot: a
    :class:`~pathlib.Path`, a name ending in ``.urdf`` or ``.xml``, a name with a ``/``, or a
    name that is not a built-in but an existing file."""
    text = str(ref)
    if isinstance(ref, Path) or text.endswith((".urdf", ".xml")) or "/" in text:
        return True
    return text not in ROBOTS and Path(text).is_file()


def bundled_robots_dir() -> Path:
    """Folder of the bundled URDF files (installed copy, or the source tree's ``robots/``)."""
    installed = Path(__file__).resolve().parents[1] / "_robots"
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[2] / "robots"


@cache
def _erd_paths(name: str) -> tuple[str, tuple[str, ...]]:
    """URDF path of an example-robot-data robot, from its loader's registry (no model built)."""
    import example_robot_data as erd

    loader = (getattr(erd.robots_loader, name) if name.endswith("Loader")
              else erd.robots_loader.ROBOTS[name])
    relative = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    model_path = loader.model_path or erd.getModelPath(relative)
    urdf = Path(model_path, relative).resolve()
    # The loader resolves package:// URIs two folders above its model path.
    return str(urdf), (str(Path(model_path, "..", "..").resolve()),)


def resolve_urdf_path(spec: RobotSpec) -> tuple[Path, tuple[str, ...]]:
    """The URDF file of a built-in robot and the folders that ``package://`` URIs resolve in."""
    if spec.source == "bundled":
        folder = bundled_robots_dir()
        return folder / spec.urdf, (str(folder),)
    urdf, package_dirs = _erd_paths(spec.urdf)
    return Path(urdf), package_dirs
