"""Golden records: summaries of reference runs, pinned so that a refactoring changes no number.

``python tests/golden.py --write`` regenerates the files in ``tests/data/golden`` (only when a
change of results is intended; say why in the commit). ``tests/test_golden.py`` compares.

Wall times (``wall_time``, ``real_time_factor``) are dropped: they are not results.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"

CASES: dict[str, list[str]] = {
    # The paper's experiment, shortened: the bundled paper configuration as `ocr reproduce` runs it.
    "reproduce-2s": ["reproduce", "--duration", "2.0"],
    # Every controller type with its arm-scaled defaults, on a redundant arm and on the paper arm.
    "panda-all-0.5s": ["run", "panda", "--duration", "0.5",
                       "--controller", "pid,pid+g,pid+oc,ik+pd,osc"],
    "planar-3dof-all-1s": ["run", "planar-3dof", "--duration", "1.0",
                           "--controller", "pid,pid+g,pid+oc,ik+pd,osc"],
    # Continuous joints (nq != nv): the Lie-group paths of the plant and of the sensitivities.
    "kinova-0.4s": ["run", "kinova", "--duration", "0.4", "--controller", "pid,pid+oc,osc"],
    # Friction, end stops, mismatch and encoder: the plant's extra-torque path.
    "plant-options": ["run", str(Path(__file__).resolve().parent / "data" / "golden_plant.toml")],
}


def record(case: str) -> dict:
    """The summary.json of a case's run, without wall times."""
    from ocr.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        code = main([*CASES[case], "--out", str(out), "--quiet", "--no-plots"])
        if code != 0:
            raise RuntimeError(f"golden case {case} exited with {code}")
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    for entry in summary["controllers"].values():
        entry.pop("wall_time", None)
        entry.pop("real_time_factor", None)
    return summary["controllers"]


def path(case: str) -> Path:
    """The golden file of a case."""
    return GOLDEN / f"{case}.json"


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/golden.py --write")
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        path(name).write_text(json.dumps(record(name), indent=1, sort_keys=True) + "\n")
        print(f"wrote {path(name)}")
