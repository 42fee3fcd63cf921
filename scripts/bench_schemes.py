"""The sensitivity schemes' cost (``bench.py --schemes``), per ``[optimal] scheme`` of pid+oc
and pid+g+oc:

- the compiled control period alone, replayed on the states of a recorded closed loop
  (bench.py's ``record``: 1 cm circle), all schemes interleaved, the minimum over repeats: µs per
  period and the ratio to ``"rk4"``;
- the whole compiled run (scripts/bench_run.py's set-up: 5 cm circle, 1 kHz, ``ocr run``'s plant
  substeps), interleaved, best of repeats: µs per sample, the ratio to ``"rk4"``, the real-time
  factor it implies, and the C++ kernel of the scheme (its period's Pinocchio calls, 4 / 2 / 1 /
  1 ``computeABADerivatives``, and the plant's ``aba``).

Every time here is the process's CPU time (``time.process_time``), not the wall clock: on a
shared, oversubscribed machine the wall clock counts the waits for a core, the CPU time only the
work (the kernel, timed the same way, is the yardstick). On an idle machine the two agree.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from bench_run import _kernel

from ocr.control.controller_type import BuildContext
from ocr.control.registry import build_controller
from ocr.control.sensitivity import SCHEMES
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim import Plant, simulate
from ocr.sim.trajectory_spec import make_trajectory

FAST = tuple(s for s in SCHEMES if s != "finite-difference")
KINDS = ("pid+oc", "pid+g+oc")
ARMS = ("paper-arm", "panda")
TARGETS = {"paper-arm": ("pid+oc", 100.0), "panda": ("pid+g+oc", 20.0)}
"""Issue 21's real-time targets per arm: (controller, factor)."""


def scheme_runs(name: str, duration: float, repeats: int) -> dict:
    """Per controller type and scheme on ``name``: the compiled whole run's wall time [s]
    (best and median of ``repeats``), µs per sample, the ratio to rk4, the real-time factor,
    and the C++ kernel per sample."""
    from ocr.experiments.presets import default_config

    substeps = int(default_config(name).plant["substeps"])
    robot = load_robot(name)
    out: dict = {"substeps": substeps}
    for kind in KINDS:
        walls: dict[str, list[float]] = {s: [] for s in FAST}
        last: dict = {}
        for _ in range(repeats):
            for scheme in FAST:
                ctrl = build_controller(robot, {"type": kind, "scheme": scheme},
                                        BuildContext(backend="compiled"))
                plant = Plant(robot.model, substeps, backend="compiled")
                kin = TaskKinematics(robot, plant.model)
                trajectory = make_trajectory({"type": "circle", "radius": 0.05, "omega": 1.0},
                                             robot.m, kin.position(robot.q_home))
                start = time.process_time()
                res = simulate(plant, ctrl, trajectory, duration, robot.q_home,
                               task_position=kin.position, on_divergence="stop")
                walls[scheme].append(time.process_time() - start)
                last[scheme] = (ctrl, plant, res)
        rows = {}
        for scheme in FAST:
            ctrl, plant, res = last[scheme]
            best = min(walls[scheme])
            rows[scheme] = {"wall": best, "wall_median": statistics.median(walls[scheme]),
                            "us_per_sample": best / len(res.t) * 1e6, "rtf": duration / best,
                            "kernel_cpp": _cpu(_kernel, ctrl, plant, res, substeps),
                            "status": res.status, "loop": res.meta["loop"]}
        for row in rows.values():
            row["x_rk4"] = row["wall"] / rows["rk4"]["wall"]
        out[kind] = rows
    return out


def _cpu(kernel: Callable[..., float], *args: object) -> float:
    """bench_run's kernel per sample [µs] (``kernel(*args)``), rescaled from its wall clock to
    CPU time."""
    wall, cpu = time.perf_counter(), time.process_time()
    per_sample = kernel(*args)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return per_sample * cpu / wall


def _per_sample(runs: dict[str, Callable[[], None]], samples: int, repeats: int) -> dict:
    """bench.py's per_sample on CPU time: µs per sample, min and median over interleaved
    repeats."""
    times: dict[str, list[float]] = {key: [] for key in runs}
    for _ in range(repeats):
        for key, run in runs.items():
            start = time.process_time()
            run()
            times[key].append((time.process_time() - start) / samples * 1e6)
    out = {}
    for key, values in times.items():
        out[key], out[key + "_median"] = min(values), statistics.median(values)
    return out


def scheme_periods(name: str, samples: int, repeats: int) -> dict:
    """µs per compiled control period of each scheme on recorded states (min over repeats),
    and the ratio to rk4, per controller type."""
    from bench import record

    robot = load_robot(name)
    rec = record(robot, samples)
    rows = list(zip(rec["t"].tolist(), rec["q"], rec["v"], rec["targets"], strict=True))
    out: dict = {}
    for kind in KINDS:
        runs = {}
        for scheme in FAST:
            ctrl = build_controller(robot, {"type": kind, "scheme": scheme},
                                    BuildContext(backend="compiled"))

            def run(ctrl=ctrl):
                ctrl.reset()
                step = ctrl.step
                for tk, q, v, target in rows:
                    step(tk, q, v, target)

            runs[scheme] = run
        t = _per_sample(runs, len(rows), repeats)
        out[kind] = {s: {"us": t[s], "us_median": t[s + "_median"], "x_rk4": t[s] / t["rk4"]}
                     for s in FAST}
    return out


def print_scheme_periods(results: dict, samples: int, repeats: int) -> None:
    """The table of :func:`scheme_periods` per arm."""
    print(f"\nsensitivity schemes: the compiled control period replayed on {samples} recorded "
          f"states (CPU µs per period, minimum over {repeats} interleaved repeats)")
    print(f"{'arm':<11}{'controller':<10}" + "".join(f"{s:>12}{'x rk4':>7}" for s in FAST))
    for arm, by in results.items():
        for kind, rows in by.items():
            print(f"{arm:<11}{kind:<10}" + "".join(
                f"{rows[s]['us']:12.2f}{rows[s]['x_rk4']:7.2f}" for s in FAST))


def print_scheme_runs(results: dict, duration: float) -> None:
    """The table of :func:`scheme_runs` per arm, with the issue's real-time targets."""
    print(f"\nsensitivity schemes: the whole compiled run ({duration:g} s at 1 kHz, 5 cm circle; "
          "best of repeats, interleaved; CPU time); x rk4 = its time over rk4's; rtf = the "
          "real-time factor that CPU time gives; C++ kern = the scheme's Pinocchio calls + the "
          "plant's aba per sample")
    print(f"{'arm':<11}{'controller':<10}{'scheme':<12}{'µs/sample':>10}{'x rk4':>7}"
          f"{'rtf':>7}{'C++ kern':>9}  target")
    for arm, by in results.items():
        for kind, rows in by.items():
            if kind == "substeps":
                continue
            for scheme, r in rows.items():
                goal = TARGETS.get(arm)
                note = ""
                if goal is not None and goal[0] == kind:
                    note = f"{goal[1]:g}x: {'met' if r['rtf'] >= goal[1] else 'not met'}"
                print(f"{arm:<11}{kind:<10}{scheme:<12}{r['us_per_sample']:10.2f}"
                      f"{r['x_rk4']:7.2f}{r['rtf']:7.1f}{r['kernel_cpp']:9.2f}  {note}")
