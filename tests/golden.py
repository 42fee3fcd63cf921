"""Golden records: summaries of reference runs, pinned so that a refactoring changes no number.

``python tests/golden.py --write`` regenerates the files in ``tests/data/golden`` (only when a
change of results is intended; say why in the commit). ``tests/test_golden.py`` compares.

The records compare within :data:`RTOL` (relative) and :data:`ATOL` (absolute), not bit for bit:
another CPU or BLAS kernel changes the last digits of a sum (0.8778927655610704 against
0.8778927655610693 on an AMD EPYC), while a real change (a gain moved by 1e-6) moves results
by about 1e-6 relative, a thousand times the tolerance (``tests/test_golden.py`` shows both).

Wall times (``wall_time``, ``real_time_factor``) are dropped: they are not results.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

GOLDEN = Path(__file__).resolve().parent / "data" / "golden"

RTOL = 1e-9
"""Relative tolerance of every numerical record of the test suite (floating point across
CPUs and BLAS kernels, not a change of results)."""
ATOL = 1e-14
"""Absolute floor of the comparison, for values that are zero up to rounding [SI units]."""
CASE_RTOL = {"plant-options": 1e-7}
"""Cases whose plant amplifies rounding more (Coulomb friction's sign, end stops, the encoder's
counts): with OpenBLAS's Prescott and SandyBridge kernels instead of this machine's, the
plant-options record moved by up to 2.6e-10 relative, the others by at most 2e-12."""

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


def record(case: str, argv: list[str] | None = None) -> dict:
    """The summary.json of a case's run (or of the command ``argv``), without wall times."""
    from ocr.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        code = main([*(argv or CASES[case]), "--out", str(out), "--quiet", "--no-plots"])
        if code != 0:
            raise RuntimeError(f"golden case {case} exited with {code}")
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    for entry in summary["controllers"].values():
        entry.pop("wall_time", None)
        entry.pop("real_time_factor", None)
    return json.loads(json.dumps(summary["controllers"], sort_keys=True))


def differences(got, expected, where: str = "", rtol: float = RTOL,
                atol: float = ATOL) -> list[str]:
    """Where two JSON values differ: numbers beyond the tolerances, anything else unequal.

    Returns:
        One line per difference, ``path: got X, expected Y`` (empty when they agree).
    """
    number = (int, float)
    if isinstance(got, bool) or isinstance(expected, bool) or not (
            isinstance(got, number) and isinstance(expected, number)):
        if isinstance(got, dict) and isinstance(expected, dict):
            out = [f"{where}/{k}: missing" for k in sorted(set(expected) - set(got))]
            out += [f"{where}/{k}: not in the record" for k in sorted(set(got) - set(expected))]
            for k in sorted(set(got) & set(expected)):
                out += differences(got[k], expected[k], f"{where}/{k}", rtol, atol)
            return out
        if isinstance(got, list) and isinstance(expected, list) and len(got) == len(expected):
            out = []
            for i, (a, b) in enumerate(zip(got, expected, strict=True)):
                out += differences(a, b, f"{where}[{i}]", rtol, atol)
            return out
        return [] if got == expected else [f"{where}: got {got!r}, expected {expected!r}"]
    if math.isclose(got, expected, rel_tol=rtol, abs_tol=atol) or (
            math.isnan(got) and math.isnan(expected)):
        return []
    return [f"{where}: got {got!r}, expected {expected!r}"]


def rtol(case: str) -> float:
    """The relative tolerance of a case's record."""
    return CASE_RTOL.get(case, RTOL)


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
