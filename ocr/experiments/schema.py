"""The experiment file's schema: every table and key, with its type, unit, default and doc.

This table is the one place where experiment keys are declared. :mod:`ocr.experiments.config`
validates against it, the studies' dotted keys are checked against it, the runner takes its
defaults from it (:func:`default`), and the key tables of docs/configuration.md are generated
from it (:func:`markdown_tables`; a test keeps the document in step). Controller keys come from
the controller registry (:mod:`ocr.control.registry`).
"""

from __future__ import annotations

from typing import Any

from ocr.backend import BACKENDS
from ocr.control.constants import SAMPLE_TIME
from ocr.control.registry import COMMON_KEYS, CONTROLLERS
from ocr.exceptions import ConfigError
from ocr.keys import BOOL, INT, LOCK, NUMBER, NUMBERS, STR, TABLE, Key, suggest
from ocr.kinematics.tasks import TASKS
from ocr.sim.mujoco_plant import INTEGRATORS
from ocr.sim.plant import DEFAULT_SUBSTEPS

__all__ = ["ENGINES", "FREE_TABLES", "SCHEMA", "TABLES", "check_document", "controller_keys",
           "default", "markdown_tables", "shared_table_keys"]

ENGINES = ("pinocchio", "mujoco")
"""Plant engines."""
MUJOCO_INTEGRATORS = tuple(INTEGRATORS)

SCHEMA: dict[str, tuple[Key, ...]] = {
    "experiment": (
        Key("name", STR, "", None, "label of the run, and of `results/<name>` without --out",
            "the file name"),
        Key("description", STR, "", None, "one line"),
        Key("start", STR, "", None, "how the start posture was chosen, one line (written by "
            "`ocr run ARM` when it moved a singular home)"),
        Key("duration", NUMBER, "s", 10.0, "simulated time (--duration overrides)"),
        Key("max_samples", INT, "", None, "cap on a run's samples, with its log's memory "
            "(--max-samples overrides)", "10000000 (4 GiB of log)"),
    ),
    "robot": (
        Key("name", STR, "", None, "a built-in (`ocr robots`), a generated `planar-N` or a "
            "random `random-SEED`"),
        Key("path", STR, "", None, "a URDF file instead, relative to the configuration file"),
        Key("frame", STR, "", None, "end-effector frame",
            "the built-in's, or the frame at the end of the longest chain"),
        Key("task", STR, "", "position", "what the frame tracks: its position, its orientation "
            "(SO(3)) or both (docs/method.md, Tasks)", choices=tuple(TASKS)),
        Key("axes", STR, "", None, "task axes, at most one per joint: a subset of `xyz` for a "
            "position task; of `x y z rx ry rz` (world axes) for a pose task, e.g. `\"xyz rx ry "
            "rz\"`; of `rx ry rz` for an orientation task",
            "the built-in's, or the world axes the frame moves along (a pose task adds the "
            "world axes it turns about)"),
        Key("lock", LOCK, "rad or m", None, "joints to lock: `{joint = value}`, or names "
            "(locked at 0); `{}` locks nothing", "the built-in's (Panda's fingers...)"),
        Key("q0", NUMBERS, "rad", None, "initial joint values, one per joint (continuous "
            "joints: an angle)", "the robot's home"),
        Key("q0_deg", NUMBERS, "deg", None, "q0 in degrees (give one of q0, q0_deg)",
            "the robot's home"),
        Key("gravity", NUMBERS, "m/s²", None, "gravity in the world frame, 3 numbers",
            "[0, 0, -9.81]"),
    ),
    "control": (
        Key("sample_time", NUMBER, "s", SAMPLE_TIME, "control period T_s; the torque is held "
            "between samples"),
        Key("torque_limit", NUMBERS, "N m", None, "per-joint bound, one value or one per joint",
            "the URDF's effort limits"),
        Key("backend", STR, "", "auto", "the compiled controllers, plant and loop when "
            "available, or pure Python (`OCR_BACKEND` overrides it; docs/performance.md)",
            choices=BACKENDS),
    ),
    "trajectory": (),  # keys per trajectory type: ocr.sim.trajectory_spec
    "plant": (
        Key("engine", STR, "", "pinocchio", "the simulator: ocr's own (Pinocchio's ABA, RK4) or "
            "MuJoCo (needs `pip install \"ocr-control[mujoco]\"`; docs/plants.md)",
            choices=ENGINES),
        Key("substeps", INT, "", DEFAULT_SUBSTEPS, "integration steps of the plant per control "
            "period"),
        Key("urdf_damping", BOOL, "", False, "apply the URDF's joint `<dynamics damping>` "
            "(both engines)"),
        Key("mujoco", TABLE, "", None, "MuJoCo engine options (keys below)", "see below"),
        Key("mismatch", TABLE, "", None, "the plant's bodies differ from the controller's model "
            "(keys below)", "none"),
        Key("friction", TABLE, "", None, "joint friction (keys below)", "none"),
        Key("encoder", TABLE, "", None, "what the controller measures (keys below)", "exact"),
        Key("joint_limits", TABLE, "", None, "spring-damper end stops at the position limits, "
            "pinocchio engine (keys below)", "none (joints pass their limits)"),
        Key("seed", INT, "", 0, "seed of the measurement noise"),
        Key("strict", BOOL, "", False, "refuse a trajectory that leaves the workspace or "
            "cannot be followed inside the joint limits (else a warning)"),
    ),
    "plant.mismatch": (
        Key("mass", NUMBER, "", 0.0, "relative spread of the link masses, in [0, 1)"),
        Key("inertia", NUMBER, "", 0.0, "relative spread of the rotational inertias, in [0, 1)"),
        Key("com", NUMBER, "", 0.0, "spread of the centres of mass, relative to the link size"),
        Key("seed", INT, "", 0, "seed of the perturbation"),
        Key("distribution", STR, "", "uniform", "how factors are drawn",
            choices=("uniform", "normal")),
    ),
    "plant.friction": (
        Key("viscous", NUMBERS, "N m s/rad", 0.0, "viscous coefficient per joint"),
        Key("coulomb", NUMBERS, "N m", 0.0, "Coulomb level per joint"),
        Key("v_eps", NUMBER, "rad/s", 1e-3, "smoothing velocity of the Coulomb term"),
        Key("effort_share", NUMBER, "", 0.0, "if > 0, each joint's Coulomb level at most this "
            "share of its effort limit (viscous: per rad/s)"),
    ),
    "plant.encoder": (
        Key("counts_per_rev", NUMBER, "", 0.0, "counts per joint turn (the paper's: 318000; "
            "0: exact)"),
        Key("position_noise", NUMBER, "rad", 0.0, "std of white noise on q"),
        Key("velocity_noise", NUMBER, "rad/s", 0.0, "std of white noise on q̇"),
        Key("velocity_from_positions", BOOL, "", False, "estimate q̇ by differencing the "
            "measured positions"),
    ),
    "plant.mujoco": (
        Key("joint_limits", BOOL, "", True, "enforce the URDF's position limits as MuJoCo "
            "constraints (soft: see docs/plants.md)"),
        Key("integrator", STR, "", "RK4", "MuJoCo's integrator", choices=MUJOCO_INTEGRATORS),
    ),
    "plant.joint_limits": (
        Key("stiffness", NUMBER, "N m/rad", 1000.0, "end-stop stiffness"),
        Key("damping", NUMBER, "N m s/rad", 10.0, "end-stop damping"),
    ),
    "output": (
        Key("dir", STR, "", None, "results folder (--out overrides); never replaced without "
            "--overwrite", "`results/<name>`"),
        Key("plots", BOOL, "", True, "write the figures"),
    ),
}
"""Table (dotted for sub-tables) → its keys. Shared gain tables and [[controllers]] come from
the controller registry."""

FREE_TABLES = ("trajectory",)
"""Tables whose keys depend on a type inside them and are checked where they are used."""


def shared_table_keys() -> dict[str, tuple[Key, ...]]:
    """The shared gain tables (``[pid]``, ``[optimal]``) and the keys each accepts."""
    out: dict[str, dict[str, Key]] = {}
    for ctype in CONTROLLERS.values():
        taken: set[str] = set()
        for table in ctype.shared_tables:
            # A table holds the keys of the first type that shares it, minus earlier tables'.
            keys = out.setdefault(table, {})
            if not keys:
                own = [k for k in ctype.keys if k.name not in taken]
                keys.update({k.name: k for k in own})
            taken |= set(keys)
    return {t: tuple(k.values()) for t, k in out.items()}


def controller_keys(kind: str) -> dict[str, Key]:
    """The keys a ``[[controllers]]`` table of a type accepts (``name``, ``type`` and its
    gains)."""
    return {k.name: k for k in COMMON_KEYS + CONTROLLERS[kind].keys}


TABLES: tuple[str, ...] = tuple(t for t in SCHEMA if "." not in t) + tuple(shared_table_keys())
"""Top-level tables of an experiment besides ``[[controllers]]``."""


def default(dotted: str) -> Any:
    """The schema default of ``table.key`` (e.g. ``"control.sample_time"``)."""
    table, _, name = dotted.rpartition(".")
    for key in SCHEMA[table]:
        if key.name == name:
            return key.default
    raise KeyError(dotted)


def check_table(table: Any, keys: dict[str, Key], where: str, source: str) -> None:
    """Unknown keys (with the closest valid one) and ill-typed values of one table."""
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{where}] must be a table")
    for name, value in table.items():
        if name not in keys:
            raise ConfigError(f"{source}: unknown key {name!r} in [{where}]; "
                              f"{suggest(name, keys, 'valid keys')}")
        why = keys[name].check(value)
        if why is not None:
            raise ConfigError(f"{source}: [{where}] {name} = {value!r} {why}")


def check_document(data: dict, source: str) -> None:
    """Keys and value types of a parsed experiment document, table by table.

    ``[[controllers]]`` tables are checked against their type's keys by the configuration
    parser, once their type is known.

    Raises:
        ConfigError: the first unknown key or ill-typed value, naming the file and the table.
    """
    top = set(TABLES) | {"controllers"}
    for name in data:
        if name not in top:
            raise ConfigError(f"{source}: unknown key {name!r} in [top level]; "
                              f"{suggest(name, top, 'valid keys')}")
    shared = shared_table_keys()
    for table, keys in list(SCHEMA.items()) + list(shared.items()):
        head, _, sub = table.partition(".")
        value = data.get(head, {})
        if sub:
            value = value.get(sub, {}) if isinstance(value, dict) else {}
        if table in FREE_TABLES:
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: [{table}] must be a table")
            continue
        check_table(value, {k.name: k for k in keys}, table, source)


def _rows(keys) -> list[str]:
    out = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for k in keys:
        kind = k.kind if not k.choices else " or ".join(f'`"{c}"`' for c in k.choices)
        out.append(f"| `{k.name}` | {kind} | {k.unit or ''} | {k.describe_default()} | {k.doc} |")
    return out


def markdown_tables() -> dict[str, str]:
    """The key tables of docs/configuration.md, by table name (``experiment``, ...,
    ``controller:pid+oc``; types with the same keys share the first one's table), as
    Markdown."""
    out = {t: "\n".join(_rows(keys)) for t, keys in SCHEMA.items() if keys}
    seen: list[tuple[Key, ...]] = []
    for name, ctype in CONTROLLERS.items():
        if ctype.keys not in seen:  # types with the same keys (pid, pid+g) share a table
            seen.append(ctype.keys)
            out[f"controller:{name}"] = "\n".join(_rows(ctype.keys))
    types = ["| `type` | what | shared tables |", "|---|---|---|"]
    types += [f"| `{c.name}` | {c.description} | "
              f"{', '.join(f'[{t}]' for t in c.shared_tables) or '-'} |"
              for c in CONTROLLERS.values()]
    out["controllers"] = "\n".join(types)
    return out
