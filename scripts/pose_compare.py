"""Every controller on a pose task and on a position task, holding the start orientation while
the frame draws a circle: second-half worst linear error [mm] and rotation angle [mrad].

    python scripts/pose_compare.py panda [--radius 0.05] [--period 4] [--duration 4]

The numbers of docs/method.md ("On any task") come from this script. The loop is the library's
controllers on the nominal plant (2 RK4 substeps), sampled at 1 kHz.
"""

from __future__ import annotations

import argparse

import numpy as np

from ocr.control import Target
from ocr.control.controller_type import BuildContext
from ocr.control.registry import CONTROLLERS
from ocr.exceptions import DivergenceError
from ocr.kinematics.tasks import PoseTarget, PoseTask, PositionTask
from ocr.robots import load_robot
from ocr.sim.plant import Plant

CONTROLLER_TYPES = ("pid", "pid+g", "pid+g+oc", "osc", "ik+pd")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot", nargs="?", default="panda")
    parser.add_argument("--radius", type=float, default=0.05, help="circle radius [m]")
    parser.add_argument("--period", type=float, default=4.0, help="circle period [s]")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    args = parser.parse_args(argv)
    arm = load_robot(args.robot)
    q0, dt, steps = arm.q_home, 1e-3, int(round(args.duration / 1e-3))
    pose = PoseTask(arm)
    start = pose.hold(q0)
    w = 2 * np.pi / args.period

    def circle(t: float) -> PoseTarget:
        c, s = np.cos(w * t), np.sin(w * t)
        r = args.radius
        return PoseTarget(start.x + r * np.array([c - 1, s, 0.0]), r * w * np.array([-s, c, 0]),
                          r * w * w * np.array([-c, -s, 0.0]), start.rotation, np.zeros(3),
                          np.zeros(3))

    print(f"{arm.name}: {args.radius * 1e3:g} mm circle in {args.period:g} s, start orientation "
          f"held; second half of {args.duration:g} s")
    print(f"{'task':9s} {'controller':10s} {'status':9s} {'linear [mm]':>12s} "
          f"{'angle [mrad]':>13s}")
    for kind in ("pose", "position"):
        task = pose if kind == "pose" else PositionTask(arm, axes="xyz")
        for name in CONTROLLER_TYPES:
            ctrl = CONTROLLERS[name].build(arm, {}, BuildContext(q0=q0, task=task))
            plant = Plant(arm.model, substeps=2)
            q, v = q0.copy(), np.zeros(arm.nv)
            ctrl.reset(q, v)
            lin, ang, status = [0.0], [0.0], "completed"
            try:
                for k in range(steps):
                    target = circle(k * dt)
                    given = target if kind == "pose" else Target(target.x, target.xd, target.xdd)
                    tau = ctrl.step(k * dt, q, v, given)
                    if k >= steps // 2 and k % 10 == 0:
                        e = pose.error(q, target)
                        lin.append(float(np.max(np.abs(e[:3]))))
                        ang.append(float(np.linalg.norm(e[3:])))
                    q, v = plant.step(q, v, tau, dt)
            except DivergenceError:
                status = "diverged"
            print(f"{kind:9s} {name:10s} {status:9s} {1e3 * max(lin):12.3f} {1e3 * max(ang):13.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
