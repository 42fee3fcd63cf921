"""The route check on a study's paths (docs/comparison.md, "The fit checks the controller's
route"): for each arm, the case of a study (the path and start of ocr/studies/configs/
random-family.toml, or of ``--study FILE``), the route a posture-holding controller takes along
it (ocr.sim.route): its closest approach to a limit as a share of the joint's range, and its
smallest singularity measure σ_min(J)/reach against the start's. ``--spread N`` also prints the
measure's largest value over N random postures (an arm poorly conditioned everywhere).

    git show 118f2b2~1:ocr/studies/configs/random-family.toml > old.toml
    python scripts/route_check.py --study old.toml random-68 random-53 random-93 random-0
    python scripts/route_check.py --spread 300 random-163
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import tomllib

from ocr.control.nullspace import bounded_joints
from ocr.experiments.config import parse_config
from ocr.experiments.presets import default_config, posture_route
from ocr.experiments.runner import build_robot, initial_configuration
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics
from ocr.sim.feasibility import check_feasible
from ocr.sim.reach import estimate_workspace
from ocr.sim.route import conditioning
from ocr.sim.trajectory_spec import make_trajectory

REPO = Path(__file__).resolve().parents[1]
STUDY = REPO / "ocr" / "studies" / "configs" / "random-family.toml"


def config_of(arm: str, cases: dict, duration: float):
    """The study's case of the arm, or ``ocr run ARM``'s default when the study has none."""
    if arm not in cases:
        return default_config(arm, duration=duration)
    case = cases[arm]
    return parse_config(dumps_toml({"robot": case["robot"], "trajectory": case["trajectory"],
                                    "experiment": {"duration": duration},
                                    "controllers": [{"type": "pid"}]}), source=arm)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arms", nargs="+")
    parser.add_argument("--study", type=Path, default=STUDY)
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--spread", type=int, default=0, metavar="N")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    cases = {c["label"]: c for c in tomllib.loads(args.study.read_text())["grid"]["case"]}
    for arm in args.arms:
        config = config_of(arm, cases, args.duration)
        robot = build_robot(config)
        q0 = initial_configuration(robot, config.robot)
        path = make_trajectory(config.trajectory, robot.m, TaskKinematics(robot).position(q0))
        route = posture_route(robot, q0)
        found = check_feasible(robot, path, args.duration, q0, route=route)
        iq, _, lo, hi = bounded_joints(robot.model)
        share = float((np.minimum(found.q[:, iq] - lo, hi - found.q[:, iq]) / (hi - lo)).min(
            initial=np.inf))
        reach, data = estimate_workspace(robot).r_max, robot.model.createData()
        ratios = [conditioning(robot, data, q, reach) for q in found.q]
        line = (f"{arm:16s} {'route' if route else 'plain IK (no null space)'}: miss "
                f"{1e3 * found.miss:.2g} mm, closest to a limit {share:.1%} of a range, "
                f"sigma_min/reach min {min(ratios):.3f} (start {ratios[0]:.3f})")
        if args.spread:
            rng_q = [pin.randomConfiguration(robot.model) for _ in range(args.spread)]
            line += f", largest over {args.spread} random postures " \
                    f"{max(conditioning(robot, data, q, reach) for q in rng_q):.3f}"
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
