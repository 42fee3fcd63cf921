"""Benchmarks of the whole run in compiled chunks (issue 21, ocr.sim.compiled_run), for
scripts/bench.py: simulate() wall time per controller type on the Python backend and compiled
(the loop in C++), real-time factors, and the compiled closed-loop period against the same
Pinocchio calls made from C++ (the optimal period's ``kernel`` and the plant's 4 x substeps
``aba``, each repeated in C++ on recorded states, so no Python call is in the bound).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from ocr.control.controller_type import BuildContext
from ocr.control.registry import build_controller
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim import Plant, simulate
from ocr.sim.trajectory_spec import make_trajectory

KINDS = ("pid", "pid+g", "pid+oc", "pid+g+oc")
KERNEL_REPEATS = 20


def _setup(name: str, kind: str, backend: str, substeps: int):
    robot = load_robot(name)
    ctrl = build_controller(robot, {"type": kind}, BuildContext(backend=backend))
    plant = Plant(robot.model, substeps, backend=backend)
    kin = TaskKinematics(robot, plant.model)
    trajectory = make_trajectory({"type": "circle", "radius": 0.05, "omega": 1.0}, robot.m,
                                 kin.position(robot.q_home))
    return robot, ctrl, plant, kin, trajectory


def _kernel(ctrl, plant, res, substeps: int) -> float:
    """The C++ kernel of one closed-loop period [µs]: the period's Pinocchio calls and the
    plant's 4 x substeps aba, repeated in C++ on 50 recorded states."""
    compiled = getattr(ctrl, "_compiled", None)
    if compiled is None:
        return float("nan")
    native, plant_native = compiled.native, plant._native
    picks = np.linspace(0, len(res.t) - 1, 50).astype(int)
    start = time.perf_counter()
    for k in picks:
        q, v, tau = res.q[k], res.v[k], res.tau[k]
        native.kernel(q, v, tau, KERNEL_REPEATS)
        plant_native.kernel(q, v, tau, 4 * substeps * KERNEL_REPEATS)
    return (time.perf_counter() - start) / (len(picks) * KERNEL_REPEATS) * 1e6


def whole_runs(name: str, duration: float, repeats: int, substeps: int | None = None,
               kinds: tuple[str, ...] = KINDS) -> dict:
    """Per controller type on ``name`` (a 5 cm circle, 1 kHz, the plant substeps of ``ocr run``'s
    generated configuration unless given): the simulate() wall time [s] on the Python backend
    and compiled (best of ``repeats``, interleaved), the speed-up, the real-time factors, µs per
    sample, the C++ kernel per sample and the ratio."""
    if substeps is None:
        from ocr.experiments.presets import default_config

        substeps = int(default_config(name).plant["substeps"])
    out: dict = {"substeps": substeps}
    for kind in kinds:
        walls: dict[str, list[float]] = {"python": [], "compiled": []}
        loops, status, res = set(), set(), None
        for _ in range(repeats):
            for backend in ("python", "compiled"):
                robot, ctrl, plant, kin, trajectory = _setup(name, kind, backend, substeps)
                res = simulate(plant, ctrl, trajectory, duration, robot.q_home,
                               task_position=kin.position, on_divergence="stop")
                walls[backend].append(res.wall_time)
                status.add(res.status)
                if backend == "compiled":
                    loops.add(res.meta["loop"])
                    kernel_args = (ctrl, plant, res)
        samples = len(res.t) if res is not None else 0
        row = {"samples": samples, "status": sorted(status), "loop": sorted(loops)}
        for backend, values in walls.items():
            row[backend] = min(values)
            row[backend + "_median"] = statistics.median(values)
            row[backend + "_rtf"] = duration / min(values)
        row["speedup"] = row["python"] / row["compiled"]
        row["us_per_sample"] = row["compiled"] / samples * 1e6
        row["kernel_cpp"] = _kernel(*kernel_args, substeps)
        row["kernel_ratio"] = row["us_per_sample"] / row["kernel_cpp"]
        out[kind] = row
    return out


def print_whole_runs(results: dict, duration: float) -> None:
    """The table of :func:`whole_runs` per arm."""
    steps = ", ".join(f"{arm} {by['substeps']}" for arm, by in results.items())
    print(f"\nwhole run (simulate, {duration:g} s at 1 kHz, 5 cm circle, plant substeps {steps}; "
          "best of repeats): the Python backend against the compiled loop; C++ kern = the "
          "period's Pinocchio calls + the plant's aba from C++ per sample (optimal periods)")
    print(f"{'arm':<11}{'controller':<10}{'python s':>9}{'rtf':>7}{'compiled s':>11}{'rtf':>8}"
          f"{'speed-up':>9}{'µs/sample':>10}{'C++ kern':>9}{'x kern':>7}  loop")
    for arm, by in results.items():
        for kind, r in by.items():
            if kind == "substeps":
                continue
            print(f"{arm:<11}{kind:<10}{r['python']:9.3f}{r['python_rtf']:7.1f}"
                  f"{r['compiled']:11.4f}{r['compiled_rtf']:8.1f}{r['speedup']:9.1f}"
                  f"{r['us_per_sample']:10.2f}{r['kernel_cpp']:9.2f}{r['kernel_ratio']:7.2f}"
                  f"  {','.join(r['loop'])}")


def pose_runs(name: str, duration: float, repeats: int, kind: str = "pid+g+oc") -> dict:
    """``ocr run NAME --task pose --controller KIND`` (the generated pose configuration: a
    circle holding the start orientation) through run_experiment, on the Python backend and
    compiled (best of ``repeats``, interleaved): wall times [s], speed-up, real-time factors and
    the loop that ran."""
    from ocr.experiments.presets import default_config
    from ocr.robots import RobotRef

    config = default_config(RobotRef(name, task="pose"), controllers=[kind], duration=duration)
    from ocr.experiments.runner import run_experiment

    walls: dict[str, list[float]] = {"python": [], "compiled": []}
    loops: set[str] = set()
    samples = 0
    for _ in range(repeats):
        for backend in ("python", "compiled"):
            res = run_experiment(config, duration=duration, backend=backend).results[kind]
            walls[backend].append(res.wall_time)
            samples = len(res.t)
            if backend == "compiled":
                loops.add(f"{res.meta['loop']} {res.meta['loop_note']}".strip())
    row: dict = {"kind": kind, "samples": samples, "loop": sorted(loops)}
    for backend, values in walls.items():
        row[backend] = min(values)
        row[backend + "_rtf"] = duration / min(values)
    row["speedup"] = row["python"] / row["compiled"]
    row["us_per_sample"] = row["compiled"] / max(samples, 1) * 1e6
    return row


def print_pose_runs(results: dict, duration: float) -> None:
    """The table of :func:`pose_runs` per arm."""
    print(f"\nwhole run on the pose task (ocr run ARM --task pose, {duration:g} s at 1 kHz; best "
          "of repeats): the Python backend against the compiled loop")
    print(f"{'arm':<11}{'controller':<10}{'python s':>9}{'rtf':>7}{'compiled s':>11}{'rtf':>8}"
          f"{'speed-up':>9}{'µs/sample':>10}  loop")
    for arm, r in results.items():
        print(f"{arm:<11}{r['kind']:<10}{r['python']:9.3f}{r['python_rtf']:7.1f}"
              f"{r['compiled']:11.4f}{r['compiled_rtf']:8.1f}{r['speedup']:9.1f}"
              f"{r['us_per_sample']:10.2f}  {','.join(r['loop'])}")
