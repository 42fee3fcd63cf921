"""``ocr controllers``: the controller types, their gain keys, units and defaults."""

from __future__ import annotations

import argparse

from ocr.control.registry import CONTROLLERS, controller_type
from ocr.tables import format_table

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``controllers``."""
    p = sub.add_parser("controllers", help="list the controller types, or one type's gains "
                       "(with the defaults it takes on an arm)")
    p.add_argument("type", nargs="?", metavar="TYPE", help="a controller type: show its keys")
    p.add_argument("--robot", metavar="ROBOT|URDF",
                   help="show the defaults TYPE takes on this arm (built-in name or URDF)")
    p.set_defaults(func=cmd_controllers)


def _shown(value: object) -> str:
    """A value on an arm as the default column and an experiment file spell it (TOML's
    ``true``/``false``, quoted strings); lists of numbers space-separated, ``-`` for none."""
    from ocr.experiments.toml_writer import toml_value

    if value is None:
        return "-"
    if isinstance(value, (list, tuple)) and all(isinstance(v, (int, float)) for v in value):
        return " ".join(f"{v:.4g}" for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return toml_value(value)


def cmd_controllers(args: argparse.Namespace) -> int:
    if args.type is None:
        types = [(c.name, c.description) for c in CONTROLLERS.values()]
        print(format_table(("type", "description"), types))
        print("`ocr controllers TYPE` shows a type's keys, units and defaults")
        return 0
    ctype = controller_type(args.type)
    on_arm: dict = {}
    prismatic: list[str] = []
    if args.robot:
        from ocr.robots import RobotRef
        from ocr.robots.joints import JointInfo

        arm = RobotRef.create(args.robot).load()
        on_arm = ctype.effective(arm, {})
        joints = JointInfo.of(arm)
        prismatic = [n for n, k in zip(joints.names, joints.kinds, strict=True)
                     if k == "prismatic"]
    rows: list[list[str]] = []
    for key in ctype.keys:
        row = [key.name, key.unit or "-", key.describe_default(), key.doc]
        if args.robot:
            row.insert(3, _shown(on_arm.get(key.name)))
        rows.append(row)
    header = ["key", "unit", "default"] + ([f"on {args.robot}"] if args.robot else []) + \
        ["meaning"]
    print(f"{ctype.name}: {ctype.description}")
    if ctype.shared_tables:
        print(f"shares the experiment tables {', '.join(f'[{t}]' for t in ctype.shared_tables)}")
    print(format_table(header, rows))
    if prismatic:
        print(f"prismatic joints ({', '.join(prismatic)}): read m for rad and N for N m in the "
              "units of their per-joint values")
    return 0
