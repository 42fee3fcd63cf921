"""The measurements of docs/method.md, through the library's classes (every arm x controller on
the circle `ocr run ARM` used before the default circle was fitted inside the workspace).

Usage: python scripts/method_measurements.py [--duration 10] [--arms a,b] [--ctrls pid,...]
       [--plant nominal|realistic] [--tc 0.02] [--lam 1e-2] [--out table.txt];
scripts/method_sweeps.sh runs the T_c, lambda, ramp and null-space sweeps.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ocr.control import CartesianPID, OnlineOptimalController, OptimalGains
from ocr.control.defaults import (
    default_joint_damping,
    default_nullspace_gains,
    default_optimal_gains,
    default_pid_gains,
    joint_inertia,
)
from ocr.control.updates import GaussNewtonGains
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim import Encoder, Friction, Mismatch, Plant, make_trajectory, simulate
from ocr.sim.reach import estimate_workspace
from ocr.studies.metrics import joint_limit_margin, null_space_drift

ARMS = ["paper-arm", "planar-3dof", "planar-7", "panda", "ur3", "ur5", "ur10", "kinova", "z1",
        "so100", "xarm7", "talos_arm", "double_pendulum"]
CTRLS = ["pid", "pid+g", "paper-oc", "gn-oc", "gn-g-oc"]


RADIUS_SCALE = {"value": 1.0}


def circle(robot):
    """The trajectory `ocr run ARM` generates (default_config_for_robot); the radius times
    RADIUS_SCALE (--radius-scale, for a reachable variant on double_pendulum)."""
    x_home = TaskKinematics(robot).position(robot.q_home)
    radius = round(0.1 * estimate_workspace(robot).r_max * RADIUS_SCALE["value"], 4)
    center = list(x_home)
    center[0] -= radius
    spec = {"type": "circle", "center": center, "radius": radius, "plane": [0, robot.m - 1],
            "omega": 1.0}
    return make_trajectory(spec, robot.m, x_home), radius


def controller(robot, kind, tc=0.02, lam=1e-2, ramp=True, null=True, model=None, nbw=10.0,
               nratio=16.0, nband=0.1):
    damping = default_joint_damping(robot)
    common = {"joint_damping": damping, "model": model}
    if kind in ("pid", "pid+g"):
        return CartesianPID(robot, default_pid_gains(robot), gravity_compensation=kind == "pid+g",
                            **common)
    if kind == "paper-oc":
        return OnlineOptimalController(robot, default_pid_gains(robot),
                                       default_optimal_gains(robot), **common)
    ns = default_nullspace_gains(robot, bandwidth=nbw, limit_ratio=nratio,
                                 limit_band=nband) if null else None
    return OnlineOptimalController(
        robot, default_pid_gains(robot, integral_time=None),
        OptimalGains.create(robot.m, robot.nv, 10.0, 10.0, 0.0), update="gauss-newton",
        gauss_newton=GaussNewtonGains.create(tc, lam, ramp),
        gravity_feedforward=kind == "gn-g-oc", nullspace=ns, **common)


def plant_for(robot, kind, seed=0):
    if kind == "nominal":
        return Plant(robot.model, substeps=2), None
    model = Mismatch(mass=0.2, seed=seed).apply(robot.model)
    # Arm-scaled friction: viscous 0.5/s of each joint's inertia, Coulomb 1 % of its effort.
    friction = Friction(viscous=tuple(0.5 * joint_inertia(robot)),
                        coulomb=tuple(0.01 * robot.effort_limit))
    return (Plant(model, substeps=2, friction=friction),
            Encoder(counts_per_rev=318000, velocity_from_positions=True))


def run(name, kind, plant_kind="nominal", duration=10.0, **kw):
    robot = load_robot(name)
    traj, radius = circle(robot)
    plant, encoder = plant_for(robot, plant_kind, kw.pop("seed", 0))
    ctrl = controller(robot, kind, **kw)
    t0 = time.perf_counter()
    res = simulate(plant, ctrl, traj, duration, robot.q_home, encoder=encoder,
                   task_position=TaskKinematics(robot, plant.model).position,
                   on_divergence="stop")
    wall = time.perf_counter() - t0
    half = res.t >= res.t[-1] / 2
    err = res.true_error
    rms = float(np.max(np.sqrt(np.mean(err[half] ** 2, axis=0)))) if half.any() else np.nan
    margin = joint_limit_margin(res, robot)
    drift = null_space_drift(res, robot)
    bounded = res.status == "completed" and res.t[-1] >= duration - 1e-9
    return {"arm": name, "ctrl": kind, "plant": plant_kind, "rms_mm": 1e3 * rms,
            "status": res.status if bounded else f"{res.status}@{res.t[-1]:.2f}",
            "margin": margin.margin, "sat": float(res.saturated.any(axis=1).mean()),
            "tau_rms": float(np.sqrt(np.mean(np.sum(res.tau**2, axis=1)))),
            "self_motion": drift.self_motion, "wall": wall, "radius": radius}


def fmt(r):
    margin = "-" if r["margin"] is None else f"{r['margin']:+.3f}"
    return (f"{r['arm']:16s} {r['ctrl']:9s} {r['plant']:9s} {r['rms_mm']:10.4f} "
            f"{r['status']:16s} {margin:>8s} {100 * r['sat']:6.1f} {r['tau_rms']:9.3f} "
            f"{r['self_motion']:8.3f} {r['wall']:6.1f}")


HEADER = (f"{'arm':16s} {'ctrl':9s} {'plant':9s} {'rms2 [mm]':>10s} {'status':16s} "
          f"{'margin':>8s} {'sat%':>6s} {'tau_rms':>9s} {'selfmot':>8s} {'wall':>6s}")


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--arms", default=",".join(ARMS))
    p.add_argument("--ctrls", default=",".join(CTRLS))
    p.add_argument("--plant", default="nominal")
    p.add_argument("--tc", type=float, default=0.02)
    p.add_argument("--lam", type=float, default=1e-2)
    p.add_argument("--noramp", action="store_true")
    p.add_argument("--nonull", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nbw", type=float, default=10.0)
    p.add_argument("--nratio", type=float, default=16.0)
    p.add_argument("--nband", type=float, default=0.1)
    p.add_argument("--radius-scale", type=float, default=1.0)
    a = p.parse_args(argv)
    RADIUS_SCALE["value"] = a.radius_scale
    print(f"# duration {a.duration} s, plant {a.plant}, T_c {a.tc}, lambda {a.lam}, "
          f"ramp {not a.noramp}, null {not a.nonull} (bw {a.nbw}, ratio {a.nratio}, band "
          f"{a.nband}), seed {a.seed}, radius x{a.radius_scale}")
    print(HEADER)
    for name in a.arms.split(","):
        for kind in a.ctrls.split(","):
            kw = {}
            if kind.startswith("gn"):
                kw = {"tc": a.tc, "lam": a.lam, "ramp": not a.noramp, "null": not a.nonull,
                      "nbw": a.nbw, "nratio": a.nratio, "nband": a.nband}
            r = run(name, kind, a.plant, a.duration, seed=a.seed, **kw)
            print(fmt(r))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
