"""Accuracy of the sensitivity schemes (``[optimal] scheme``, docs/performance.md, "Cheaper
sensitivity steps"): for each arm and scheme,

- ``sens``: the sensitivities over a run of pid+g+oc with its optimiser frozen (F_o = 0, so
  every scheme sees the same states and torques): the largest relative difference of S_q, S_v
  to ``"rk4"`` over the samples (each sample against its largest rk4 entry);
- ``fd``: the closed-loop check of ``ocr verify`` (ocr.checks.closed_loop, Gauss-Newton with
  gravity and the null space, 0.5 s): S_q, S_v and the gradient against central differences of
  the simulated loop, relative;
- ``track``: pid+g+oc with its defaults on the path ``ocr run ARM`` fits (nominal plant): the
  worst-axis second-half RMS [m], and its ratio to ``"rk4"``'s.

Usage:
    python scripts/scheme_accuracy.py                       # the bundled arms and 3 random ones
    python scripts/scheme_accuracy.py --arms panda --duration 5 --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ocr.checks.closed_loop import compare_sensitivities
from ocr.control.defaults import default_nullspace_gains
from ocr.control.sensitivity import SCHEMES
from ocr.experiments.presets import default_config
from ocr.experiments.runner import build_robot, initial_configuration, run_experiment

ARMS = ("paper-arm", "panda", "kinova", "ur5", "random-0", "random-1", "random-2")
FAST = tuple(s for s in SCHEMES if s != "finite-difference")


def frozen_run(robot, q0, scheme: str, duration: float):
    """S_q, S_v at every sample of pid+g+oc with F_o frozen at 0: (K, n, m) each."""
    from ocr.checks.closed_loop import _wiggle
    from ocr.control import OnlineOptimalController
    from ocr.control.defaults import (
        default_gauss_newton_gains,
        default_joint_damping,
        default_optimal_gains,
        default_pid_gains,
    )
    from ocr.sim import Plant

    ctrl = OnlineOptimalController(
        robot, default_pid_gains(robot, q=q0), default_optimal_gains(robot, q=q0),
        joint_damping=default_joint_damping(robot, q=q0), update="gauss-newton",
        gauss_newton=default_gauss_newton_gains(), gravity_feedforward=True,
        nullspace=default_nullspace_gains(robot, q=q0), freeze=True, scheme=scheme)
    plant, traj = Plant(robot.model, substeps=2), _wiggle(robot, 0.03, q0)
    ctrl.reset(q0)
    q, v = q0.copy(), np.zeros(robot.nv)
    s_q, s_v = [], []
    for k in range(int(round(duration / ctrl.sample_time))):
        t = k * ctrl.sample_time
        tau = ctrl.step(t, q, v, traj(t))
        s_q.append(ctrl.state.s_q.copy())
        s_v.append(ctrl.state.s_v.copy())
        q, v = plant.step(q, v, tau, ctrl.sample_time)
    return np.array(s_q), np.array(s_v)


def _rel(a: np.ndarray, ref: np.ndarray) -> float:
    """Largest over samples of max|a - ref| / max|ref| (per sample)."""
    axes = tuple(range(1, ref.ndim))
    scale = np.max(np.abs(ref), axis=axes)
    diff = np.max(np.abs(a - ref), axis=axes)
    ok = scale > 0
    return float(np.max(diff[ok] / scale[ok])) if ok.any() else 0.0


def measure(arm: str, duration: float, fd: bool, track: bool = True) -> dict:
    config = default_config(arm, controllers=["pid+g+oc"])
    robot = build_robot(config)
    q0 = initial_configuration(robot, config.robot)
    out: dict = {"n": robot.nv, "sens": {}, "fd": {}, "track": {}}
    ref = frozen_run(robot, q0, "rk4", 1.0)
    for scheme in FAST:
        got = ref if scheme == "rk4" else frozen_run(robot, q0, scheme, 1.0)
        out["sens"][scheme] = {"S_q": _rel(got[0], ref[0]), "S_v": _rel(got[1], ref[1])}
        if fd:
            cmp = compare_sensitivities(robot, q0=q0, scheme=scheme, update="gauss-newton",
                                        gravity_feedforward=True,
                                        nullspace=default_nullspace_gains(robot, q=q0))
            out["fd"][scheme] = {
                k: float(np.max(np.abs(mine - theirs)) / max(np.max(np.abs(theirs)), 1e-300))
                for k, mine, theirs in (("S_q", cmp.s_q, cmp.fd_s_q), ("S_v", cmp.s_v, cmp.fd_s_v),
                                        ("gradient", cmp.gradient, cmp.fd_gradient))}
    if not track:
        return out
    specs = tuple({"name": s, "type": "pid+g+oc", "scheme": s} for s in FAST)
    config = dataclasses.replace(config, controllers=specs)
    start = time.perf_counter()
    run = run_experiment(config, duration=duration)
    out["track_wall"] = time.perf_counter() - start
    for scheme, summary in run.summaries.items():
        worst = max((e.rms_second_half for e in summary.error.values()
                     if e.rms_second_half is not None), default=None)
        out["track"][scheme] = {"status": summary.status, "worst_rms": worst,
                                "wall": summary.wall_time}
    base = out["track"]["rk4"]["worst_rms"]
    for row in out["track"].values():
        row["ratio"] = None if not base or row["worst_rms"] is None else row["worst_rms"] / base
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", nargs="*", default=list(ARMS))
    parser.add_argument("--duration", type=float, default=10.0, help="tracking run [s]")
    parser.add_argument("--no-fd", action="store_true", help="skip the closed-loop FD check")
    parser.add_argument("--no-track", action="store_true", help="skip the tracking runs")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    report = {}
    for arm in args.arms:
        r = report[arm] = measure(arm, args.duration, not args.no_fd, not args.no_track)
        for scheme in FAST:
            s = r["sens"][scheme]
            t = r["track"].get(scheme, {"worst_rms": None, "ratio": None, "status": "-"})
            f = r["fd"].get(scheme, {})
            fd_txt = " ".join(f"{f[k]:.1e}" for k in ("S_q", "S_v", "gradient")) if f else "-"
            rms = "-" if t["worst_rms"] is None else f"{t['worst_rms']:.3e}"
            ratio = "-" if t["ratio"] is None else f"{t['ratio']:.4f}"
            print(f"{arm:<10}{r['n']:>3} {scheme:<11} vs rk4 S_q {s['S_q']:.1e} S_v "
                  f"{s['S_v']:.1e} | vs FD (S_q S_v grad) {fd_txt} | worst RMS {rms} "
                  f"(x rk4 {ratio}) {t['status']}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
