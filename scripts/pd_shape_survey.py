"""Which cases of a study the default PD is full-matrix on (issue 18, docs/method.md,
"The PD's form"): ``python scripts/pd_shape_survey.py STUDY.toml ...``.

For each study, one line: how many cases (each with its robot, start posture, task and sample
time, as the study's runs have them), and the labels of those on which ``pd_shape = "auto"``
gives the full matrix (``ocr.control.defaults.pd_shape``). With ``--unstable``: those whose
diagonal default PD is unstable as sampled, on any task (auto keeps the diagonal one on tasks
with rotational axes).
"""

from __future__ import annotations

import argparse
import sys
import warnings

from ocr.control.defaults import default_joint_damping, pd_shape, task_inertia
from ocr.control.loop_modes import SAMPLED_TOLERANCE, sampled_radius
from ocr.exceptions import OcrError
from ocr.experiments.config import parse_config
from ocr.experiments.runner import build_robot, build_task, initial_configuration
from ocr.experiments.schema import default
from ocr.studies import parse_study


def _unstable(robot, q0, task, ts) -> bool:
    lam = task_inertia(robot, q0, task=task)
    damping = default_joint_damping(robot, q=q0, task=task)
    return sampled_radius(robot, 625.0 * lam, 50.0 * lam, ts, q0, damping,
                          task) > 1 + SAMPLED_TOLERANCE


def survey(path: str, unstable: bool = False) -> tuple[int, list[str]]:
    """(cases, labels of the full-matrix ones, or with ``unstable`` of those whose diagonal PD
    is unstable as sampled) of the study file at ``path``."""
    with open(path, encoding="utf-8") as f:
        study = parse_study(f.read(), source=path)
    seen: set[str] = set()
    full: list[str] = []
    for spec in study.runs():
        label = str(spec.params["case"])
        if label in seen:
            continue
        seen.add(label)
        config = parse_config(spec.config_text, source=label)
        robot = build_robot(config)
        q0 = initial_configuration(robot, config.robot)
        task = None if config.robot.get("task", "position") == "position" \
            else build_task(config, robot)
        ts = float(config.control.get("sample_time", default("control.sample_time")))
        if _unstable(robot, q0, task, ts) if unstable else pd_shape(robot, q0, task, ts) == "full":
            full.append(label)
    return len(seen), full


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="+", help="study files (a sweep's study.toml)")
    parser.add_argument("--unstable", action="store_true",
                        help="the cases whose diagonal default PD is unstable as sampled")
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the start checks' warnings: not what is counted here
        for path in args.studies:
            try:
                count, found = survey(path, args.unstable)
            except (OSError, OcrError) as exc:
                print(f"pd_shape_survey: {exc}", file=sys.stderr)
                return 2
            what = "diagonal PD unstable as sampled" if args.unstable else "full-matrix PD"
            print(f"{path}: {count} cases, {what} on {len(found)}: {', '.join(found) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
