"""Benchmark: whole runs on a realistic plant, the Python plant against the compiled one.

The plant of the contest's ``realistic-1`` (docs/comparison.md): masses and inertias ±20 %
(seed 1), joint friction (0.01 N m s/rad viscous, 0.02 N m Coulomb), the paper's encoders
(318 000 counts per revolution, velocities differenced). Before friction and end stops were
compiled such a plant ran in Python, and so did its loop; now both run compiled. Each row is the
same run with the controller's period compiled and the plant (and so the loop) on the Python
backend or compiled, best of ``--repeats`` interleaved, with the speed-up::

    python scripts/bench_realistic.py [--duration 2] [--repeats 2] [--arms paper-arm,panda]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from ocr.control.controller_type import BuildContext
from ocr.control.registry import build_controller
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim import Plant, simulate
from ocr.sim.mismatch import perturb_model
from ocr.sim.plant import Encoder, Friction
from ocr.sim.trajectory_spec import make_trajectory

KINDS = ("pid", "pid+g", "pid+oc", "pid+g+oc")


def one_run(name: str, kind: str, plant_backend: str, duration: float) -> tuple[float, str]:
    """(wall time [s], loop) of one run on the realistic plant."""
    robot = load_robot(name)
    ctrl = build_controller(robot, {"type": kind}, BuildContext(backend="auto"))
    model = perturb_model(robot.model, mass=0.2, inertia=0.2, seed=1)
    plant = Plant(model, 2, friction=Friction(viscous=0.01, coulomb=0.02),
                  backend=plant_backend)
    kin = TaskKinematics(robot, plant.model)
    trajectory = make_trajectory({"type": "circle", "radius": 0.05, "omega": 1.0}, robot.m,
                                 kin.position(robot.q_home))
    res = simulate(plant, ctrl, trajectory, duration, robot.q_home, task_position=kin.position,
                   encoder=Encoder(counts_per_rev=318000, velocity_from_positions=True), seed=1,
                   on_divergence="stop")
    return res.wall_time, res.meta["loop"]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--arms", default="paper-arm,panda,kinova")
    args = parser.parse_args(argv)
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    print(f"realistic-1 plant, {args.duration:g} s at 1 kHz, 5 cm circle, plant substeps 2, "
          f"best of {args.repeats}; load average {load} at the start")
    print(f"{'arm':<11}{'controller':<10}{'Python plant s':>15}{'compiled s':>11}"
          f"{'speed-up':>9}{'rtf':>7}  loop")
    for name in args.arms.split(","):
        for kind in KINDS:
            walls: dict[str, list[float]] = {"python": [], "compiled": []}
            loop = ""
            for _ in range(args.repeats):
                for backend in walls:
                    wall, ran = one_run(name, kind, backend, args.duration)
                    walls[backend].append(wall)
                    loop = ran if backend == "compiled" else loop
            py, cc = min(walls["python"]), min(walls["compiled"])
            print(f"{name:<11}{kind:<10}{py:15.3f}{cc:11.3f}{py / cc:9.1f}"
                  f"{args.duration / cc:7.1f}  {loop}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
