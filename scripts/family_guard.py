"""The Gauss-Newton guard on the random-arm family, before and after (docs/comparison.md, "The
guard"): for each arm, the case of the bundled family study (ocr/studies/configs/random-family.toml:
the path and start `ocr run ARM` fits) on one plant, 4 s, with pid, pid+g and pid+g+oc with
``guard = false`` (before) and ``guard = true`` (after, the default) in the same run; prints the
worst-axis second-half RMS [mm], when the guard tripped, and the pass and worse-than-pid counts.

    python scripts/family_guard.py --plant nominal --out guard.json random-0 random-53 ...

``--before guard_handback=pid`` makes "before" the guard with that setting instead (any
``[optimal]`` key; true/false and numbers are read as such): the hand-back of the first guard.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time
import warnings
from pathlib import Path

import numpy as np
import tomllib

REPO = Path(__file__).resolve().parents[1]
STUDY = Path(os.environ.get("FAMILY_STUDY",
                            REPO / "ocr" / "studies" / "configs" / "random-family.toml"))
"""The study whose cases are run (``FAMILY_STUDY=path`` for another, e.g. the old paths)."""
LIMIT_TOLERANCE = 1e-3  # [rad or m], as scripts/family_contest.py


def one(args: tuple[str, str, dict]) -> dict:
    """The four runs of one arm on one plant ("before" with the keys ``before``)."""
    arm, plant, before = args
    warnings.simplefilter("ignore")
    from ocr.control.nullspace import bounded_joints
    from ocr.experiments.config import parse_config
    from ocr.experiments.runner import run_experiment
    from ocr.experiments.toml_writer import dumps_toml
    from ocr.studies import parse_study

    study = parse_study(STUDY.read_text(), source=str(STUDY))
    spec = next(s for s in study.runs() if s.controller == "pid+g+oc"
                and s.params["case"] == arm and s.params["plant_kind"] == plant)
    data = tomllib.loads(spec.config_text)
    ours = dict(data["controllers"][0])
    data["controllers"] = [{"type": "pid", "name": "pid"}, {"type": "pid+g", "name": "pid+g"},
                           {**ours, "name": "after"},
                           {**ours, "name": "before", **before}]
    t0 = time.time()
    run = run_experiment(parse_config(dumps_toml(data), source=arm), on_divergence="stop")
    iq, _, lo, hi = bounded_joints(run.robot.model)
    out = {"arm": arm, "plant": plant, "wall": round(time.time() - t0),
           "trip": run.results["after"].meta.get("guard_tripped_at")}
    for name, res in run.results.items():
        q = res.q[:, iq]
        excess = float(np.max(np.maximum(lo - q, q - hi), initial=0.0)) if iq.size else 0.0
        s = run.summaries[name]
        out[name] = {"status": s.status, "rms": s.worst_rms_second_half, "exc": excess}
    return out


def passes(row: dict, name: str) -> bool:
    """The issue's targets (scripts/family_contest.py)."""
    o, p, g = row[name], row["pid"], row["pid+g"]
    return (o["status"] == "completed" and o["rms"] * 10 <= p["rms"]
            and (g["status"] != "completed" or o["rms"] <= g["rms"])
            and o["exc"] <= LIMIT_TOLERANCE)


def worse(row: dict, name: str) -> bool:
    """Did not complete, or worse than a pid that did."""
    o, p = row[name], row["pid"]
    return o["status"] != "completed" or (p["status"] == "completed" and o["rms"] > p["rms"])


def _setting(text: str) -> tuple[str, object]:
    """KEY=VALUE with VALUE read as TOML (true, 0.05) or else as a string."""
    key, _, value = text.partition("=")
    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arms", nargs="+")
    parser.add_argument("--plant", default="nominal", choices=["nominal", "realistic-1f"])
    parser.add_argument("--out", default="guard.json")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--before", action="append", default=[], metavar="KEY=VALUE",
                        help="the 'before' controller's [optimal] keys (default guard=false)")
    args = parser.parse_args()
    before = dict(_setting(kv) for kv in args.before) or {"guard": False}
    rows = []
    mm = lambda x: "-" if x["status"] != "completed" else f"{1e3 * x['rms']:.3g}"  # noqa: E731
    with mp.Pool(args.workers) as pool:
        for row in pool.imap(one, [(a, args.plant, before) for a in args.arms]):
            rows.append(row)
            print(f"{row['arm']:16s} pid {mm(row['pid'])} pid+g {mm(row['pid+g'])} before "
                  f"{mm(row['before'])} after {mm(row['after'])} tripped at {row['trip']}",
                  flush=True)
            Path(args.out).write_text(json.dumps(rows, indent=1))
    for name in ("before", "after"):
        print(f"{name}: pass {sum(passes(r, name) for r in rows)}, worse than pid "
              f"{sum(worse(r, name) for r in rows)}, of {len(rows)}")


if __name__ == "__main__":
    main()
