"""Benchmarks of the control and simulation hot path against its Pinocchio kernel lower bound.

For each arm (the built-ins paper-arm, planar-3dof, ur5, panda and generated planar chains of
2, 5, 10, 20 and 50 links) a short closed loop (PID + OC on a 1 cm circle) is recorded, then
replayed sample by sample to time, in the same process and on the same states:

- ``CartesianPID.step`` and ``OnlineOptimalController.step`` (sensitivities included), and the
  raw Pinocchio calls each needs (its kernel): ``computeJointJacobians`` +
  ``updateFramePlacement`` + ``getFrameJacobian``, plus 4 ``computeABADerivatives`` per RK4
  sensitivity step for PID + OC;
- ``Plant.step`` with 4 RK4 substeps (the default of ``paper.toml`` and of the experiment
  factory), against its kernel of 4 x 4 ``aba`` calls;
- the analytic (``scheme="rk4"``) against the finite-difference sensitivities: time per step
  and the relative difference of S_q, S_v after the replay (τ_o frozen, so both see the same
  torques).

With the compiled backend built, the control period is also timed on both backends for pid+oc
and pid+g+oc (Gauss-Newton, gravity, the null space): the Python period, the compiled one
(``ocr._native.OptimalPeriod``, one call) and the same Pinocchio calls made from C++ (its
``kernel``), and the closed loop (compiled controller + compiled plant, stepped from Python)
against the C++ kernels of both. The tables above time the Python backend
(``backend="python"``). Then the whole run (scripts/bench_run.py: simulate() with the loop in
C++, ocr.sim.compiled_run) per controller type on paper-arm and Panda, against the Python
backend and against the C++ kernel of its period; the issue-21 target on the closed-loop
period reads that row; and the pose task's whole run (``ocr run panda --task pose``, pid+g+oc)
on both backends.

``--task pose`` (or ``orientation``) times only the control period of pid+g+oc (its defaults on
that task: Gauss-Newton, gravity, the null space with the kinematic metric) on Panda and Kinova,
Python against compiled and its C++ kernel, on a recorded closed loop that holds the start pose
with a 1 cm circle and a 0.1 rad turn.

Then the real-time factor of the paper's experiment (``ocr reproduce``: both controllers, 20 s
at 1 kHz) and of Panda on a 20 s circle (PID + OC, the generated configuration of ``ocr run``),
and a log-log plot of the cost against the number of joints. The tables above use the Python
plant; the real-time factors run with the plant backend ``auto`` (compiled when built) and again
with ``OCR_BACKEND=python``. Each time is the minimum over
repeats (interleaved, medians in the JSON) of the mean over the replayed samples
(time.perf_counter).

Usage:
    python scripts/bench.py                  # full run (a few minutes), writes the plot
    python scripts/bench.py --quick          # under a minute; experiments shortened to 2 s, no plot
    python scripts/bench.py --json out.json  # also save every number
    python scripts/bench.py --task pose      # only the pose-task period table (panda, kinova)
    python scripts/bench.py --schemes        # only the sensitivity schemes' whole-run table
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ocr.control import CartesianPID, OnlineOptimalController, OptimalGains, Target
from ocr.control.defaults import (
    default_gauss_newton_gains,
    default_joint_damping,
    default_nullspace_gains,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.kinematics import TaskKinematics
from ocr.robots import RobotModel, load_robot
from ocr.robots.planar import planar_arm_urdf, uniform_planar_links
from ocr.sim import Plant, simulate

ROOT = Path(__file__).resolve().parents[1]
BUILTINS = ("paper-arm", "planar-3dof", "ur5", "panda")
CHAINS = (2, 5, 10, 20, 50)
PLANT_SUBSTEPS = 4
TARGETS = {"loop_ratio": 2.5, "paper_rtf": 50.0, "panda_rtf": 10.0, "fd_speedup_7dof": 5.0}


def machine_info() -> dict:
    """CPU model, cores, Python, numpy and Pinocchio versions, BLAS core type."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import ocr

    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "pinocchio": pin.__version__,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "(unset)"),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "(unset)"),
            "ocr": str(Path(ocr.__file__).parent)}


def chain_robot(n: int, folder: Path) -> RobotModel:
    """A generated n-link planar chain on axes xz, curled like the paper arm's home."""
    path = folder / f"planar{n}.urdf"
    path.write_text(planar_arm_urdf(uniform_planar_links(n), name=f"planar{n}"))
    bend = np.radians(90.0) / max(n - 1, 1)
    home = np.r_[np.radians(-60.0), np.full(n - 1, bend)]
    return load_robot(path, axes="xz", q_home=home)


def joint_damping(robot: RobotModel) -> np.ndarray:
    """The default joint damping, except on the generated chains (zero, see the docs: the
    default B = 20 diag(M) makes their sampled loop unstable at 1 kHz within a few samples)."""
    if robot.name.startswith("planar") and robot.name[6:].isdigit():
        return np.zeros(robot.nv)
    return default_joint_damping(robot)


def controllers(robot: RobotModel, **oc_kwargs) -> tuple[CartesianPID, OnlineOptimalController]:
    """PID and PID + OC with the arm-scaled default gains."""
    pid, damping = default_pid_gains(robot), joint_damping(robot)
    return (CartesianPID(robot, pid, joint_damping=damping),
            OnlineOptimalController(robot, pid, oc_kwargs.pop("optimal", None)
                                    or default_optimal_gains(robot), joint_damping=damping,
                                    **oc_kwargs))


def record(robot: RobotModel, samples: int) -> dict:
    """A closed loop of PID + OC on a 1 cm circle: states, targets and torques per sample.

    Long generated chains go unstable at 1 kHz with the default gains; their recording stops
    there and keeps the samples before the last 5 (replays then reset the controller at its
    end and start again, so the timings still cover the requested number of samples).
    """
    kin = TaskKinematics(robot)
    x0 = kin.position(robot.q_home)
    u, w = np.zeros(robot.m), np.zeros(robot.m)
    u[0], w[-1] = 1.0, 1.0

    def circle(t: float) -> Target:
        c, s = np.cos(2.0 * t), np.sin(2.0 * t)
        return Target(x0 + 0.01 * ((c - 1.0) * u + s * w), 0.02 * (-s * u + c * w))

    _, oc = controllers(robot)
    res = simulate(Plant(robot.model, PLANT_SUBSTEPS), oc, circle, (samples - 1) * 1e-3,
                   robot.q_home, task_position=kin.position, on_divergence="stop")
    keep = len(res.t) if res.status == "completed" else len(res.t) - 5
    if keep < 10:
        raise RuntimeError(f"{robot.name}: the recording run {res.status}: {res.message}")
    return {"t": res.t[:keep], "q": res.q[:keep], "v": res.v[:keep], "tau": res.tau[:keep],
            "targets": [circle(t) for t in res.t[:keep]], "status": res.status}


def per_sample(runs: dict[str, Callable[[], None]], samples: int, repeats: int) -> dict:
    """Time per sample [µs] of each ``run`` (one replay of the samples): ``key`` the minimum
    over repeats, ``key_median`` the median. The runs are interleaved within each repeat, so
    that a burst of load on a shared machine hits a step and its kernel alike."""
    times: dict[str, list[float]] = {key: [] for key in runs}
    for _ in range(repeats):
        for key, run in runs.items():
            start = time.perf_counter()
            run()
            times[key].append((time.perf_counter() - start) / samples * 1e6)
    out = {}
    for key, values in times.items():
        out[key], out[key + "_median"] = min(values), statistics.median(values)
    return out


def time_robot(robot: RobotModel, rec: dict, samples: int, repeats: int) -> dict:
    """Controller and plant steps and their kernels on the recorded samples [µs per step]."""
    model, fid, world = robot.model, robot.frame_id, pin.LOCAL_WORLD_ALIGNED
    t, qs, vs, taus, targets = rec["t"], rec["q"], rec["v"], rec["tau"], rec["targets"]
    rows = list(zip(t.tolist(), qs, vs, taus, targets, strict=True))
    repeats = max(repeats, -(-samples * repeats // len(rows)))  # same samples on short records
    samples = len(rows)
    pid, oc = controllers(robot, backend="python")
    plant = Plant(model, PLANT_SUBSTEPS, backend="python")
    data = model.createData()

    def replay(ctrl):
        def run():
            ctrl.reset()
            step = ctrl.step
            for tk, q, v, _, target in rows:
                step(tk, q, v, target)
        return run

    def plant_run():
        step = plant.step
        for _, q, v, tau, _ in rows:
            step(q, v, tau, 1e-3)

    def kernel(aba_derivatives: int = 0, aba: int = 0, kinematics: bool = True):
        jj, ufp, gfj = pin.computeJointJacobians, pin.updateFramePlacement, pin.getFrameJacobian
        ader, fwd = pin.computeABADerivatives, pin.aba

        def run():
            for _, q, v, tau, _ in rows:
                if kinematics:
                    jj(model, data, q)
                    ufp(model, data, fid)
                    gfj(model, data, fid, world)
                for _ in range(aba_derivatives):
                    ader(model, data, q, v, tau)
                for _ in range(aba):
                    fwd(model, data, q, v, tau)
        return run

    out = {"n": robot.nv, "m": robot.m, "samples": samples, "repeats": repeats,
           "recording": rec["status"]}
    out.update(per_sample({
        "pid": replay(pid), "pid_oc": replay(oc), "plant": plant_run, "kernel_pid": kernel(),
        "kernel_pid_oc": kernel(aba_derivatives=4),
        "kernel_plant": kernel(aba=4 * PLANT_SUBSTEPS, kinematics=False)}, samples, repeats))
    for key in ("pid", "pid_oc", "plant"):
        out[key + "_ratio"] = out[key] / out["kernel_" + key]
    out["loop_ratio"] = (out["pid_oc"] + out["plant"]) / (out["kernel_pid_oc"]
                                                           + out["kernel_plant"])
    return out


def plant_backends(robot: RobotModel, rec: dict, samples: int, repeats: int) -> dict | None:
    """The plant period [µs] in Python, compiled, and its C++ kernel (16 ``aba`` from C++), on
    the recorded states; None when the compiled backend is not available."""
    from ocr.backend import compiled_status

    if not compiled_status()[0]:
        return None
    rows = list(zip(rec["q"], rec["v"], rec["tau"], strict=True))
    repeats = max(repeats, -(-samples * repeats // len(rows)))
    python = Plant(robot.model, PLANT_SUBSTEPS, backend="python")
    compiled = Plant(robot.model, PLANT_SUBSTEPS, backend="compiled")
    native, calls = compiled._native, 4 * PLANT_SUBSTEPS

    def stepping(plant):
        def run():
            step = plant.step
            for q, v, tau in rows:
                step(q, v, tau, 1e-3)
        return run

    def cpp_kernel():
        kernel = native.kernel
        for q, v, tau in rows:
            kernel(q, v, tau, calls)

    out = per_sample({"python": stepping(python), "compiled": stepping(compiled),
                      "kernel_cpp": cpp_kernel}, len(rows), repeats)
    out["speedup"] = out["python"] / out["compiled"]
    out["kernel_ratio"] = out["compiled"] / out["kernel_cpp"]
    return out


def _pid_g_oc(robot: RobotModel, backend: str) -> OnlineOptimalController:
    """pid+g+oc with its defaults: Gauss-Newton, gravity feed-forward, the null space."""
    return controllers(robot, update="gauss-newton", gauss_newton=default_gauss_newton_gains(),
                       gravity_feedforward=True, nullspace=default_nullspace_gains(robot),
                       backend=backend)[1]


def period_backends(robot: RobotModel, rec: dict, samples: int, repeats: int) -> dict | None:
    """The control period [µs] of pid+oc and pid+g+oc in Python, compiled, and the same
    Pinocchio calls from C++ (``OptimalPeriod.kernel``); the closed loop (compiled controller +
    compiled plant) against both C++ kernels. None when the compiled backend is not available."""
    from ocr.backend import compiled_status

    if not compiled_status()[0]:
        return None
    rows = list(zip(rec["t"].tolist(), rec["q"], rec["v"], rec["tau"], rec["targets"],
                    strict=True))
    repeats = max(repeats, -(-samples * repeats // len(rows)))
    plant = Plant(robot.model, PLANT_SUBSTEPS, backend="compiled")
    plant_native, calls = plant._native, 4 * PLANT_SUBSTEPS
    out: dict = {}
    for name, make in (("pid+oc", lambda b: controllers(robot, backend=b)[1]),
                       ("pid+g+oc", lambda b: _pid_g_oc(robot, b))):
        py, cc = make("python"), make("compiled")
        native = cc._compiled.native

        def replay(ctrl):
            def run():
                ctrl.reset()
                step = ctrl.step
                for tk, q, v, _, target in rows:
                    step(tk, q, v, target)
            return run

        def cpp_kernel(native=native):
            kernel = native.kernel
            for _, q, v, tau, _ in rows:
                kernel(q, v, tau, 1)

        def loop(ctrl=cc):
            ctrl.reset()
            step, plant_step = ctrl.step, plant.step
            for tk, q, v, tau, target in rows:
                step(tk, q, v, target)
                plant_step(q, v, tau, 1e-3)

        def loop_kernel(native=native):
            kernel, plant_kernel = native.kernel, plant_native.kernel
            for _, q, v, tau, _ in rows:
                kernel(q, v, tau, 1)
                plant_kernel(q, v, tau, calls)

        t = per_sample({"python": replay(py), "compiled": replay(cc), "kernel_cpp": cpp_kernel,
                        "loop": loop, "loop_kernel_cpp": loop_kernel}, len(rows), repeats)
        t["speedup"] = t["python"] / t["compiled"]
        t["kernel_ratio"] = t["compiled"] / t["kernel_cpp"]
        t["loop_ratio"] = t["loop"] / t["loop_kernel_cpp"]
        out[name] = t
    return out


def sensitivity_schemes(robot: RobotModel, rec: dict, samples: int, repeats: int) -> dict:
    """Analytic (rk4) against finite-difference sensitivities: µs per step and agreement."""
    rows = list(zip(rec["t"].tolist(), rec["q"], rec["v"], rec["targets"], strict=True))
    rows = rows[:samples]
    frozen = OptimalGains.create(robot.m, robot.nv, 10.0, 10.0, 0.0)
    runs, ctrls = {}, {}
    for scheme in ("rk4", "finite-difference"):
        _, ctrl = ctrls[scheme] = controllers(robot, optimal=frozen, scheme=scheme, freeze=True,
                                              backend="python")

        def run(ctrl=ctrl):
            ctrl.reset()
            for tk, q, v, target in rows:
                ctrl.step(tk, q, v, target)

        runs[scheme] = run
    out = per_sample(runs, len(rows), repeats)
    (aq, av), (fq, fv) = ((ctrls[s][1].s_q, ctrls[s][1].s_v) for s in runs)
    out["rel_diff_S_q"] = float(np.max(np.abs(fq - aq)) / np.max(np.abs(aq)))
    out["rel_diff_S_v"] = float(np.max(np.abs(fv - av)) / np.max(np.abs(av)))
    out["speedup"] = out["finite-difference"] / out["rk4"]
    out["samples"] = len(rows)
    return out


def real_time_factors(duration: float, repeats: int, backend: str | None = None) -> dict:
    """Real-time factors of the paper's experiment and of Panda on a circle (PID + OC): the
    best of ``repeats`` runs of each (each run's own ``wall_time``, set-up excluded), with
    ``OCR_BACKEND`` set to ``backend`` (None: as it is)."""
    if backend is not None:
        saved = os.environ.get("OCR_BACKEND")
        os.environ["OCR_BACKEND"] = backend
        try:
            return real_time_factors(duration, repeats)
        finally:
            if saved is None:
                os.environ.pop("OCR_BACKEND")
            else:
                os.environ["OCR_BACKEND"] = saved
    from ocr.experiments.presets import default_config, paper_config
    from ocr.experiments.runner import run_experiment

    panda_config = default_config("panda", controllers=["pid+oc"], trajectory="circle",
                                  duration=duration)
    panda_g_config = default_config("panda", controllers=["pid+g+oc"], trajectory="circle",
                                    duration=duration)
    walls: dict[str, list[float]] = {}
    out: dict = {"duration": duration, "repeats": repeats,
                 "panda_substeps": int(panda_config.plant["substeps"])}
    for _ in range(repeats):
        start = time.perf_counter()
        paper = run_experiment(paper_config(), duration=duration)
        walls.setdefault("paper_total", []).append(time.perf_counter() - start)
        for name, res in paper.results.items():
            walls.setdefault(f"paper_{name}", []).append(res.wall_time)
        res = run_experiment(panda_config, duration=duration).results["pid+oc"]
        out["panda_status"] = res.status
        walls.setdefault("panda", []).append(res.wall_time)
        res = run_experiment(panda_g_config, duration=duration).results["pid+g+oc"]
        out["panda_g_status"] = res.status
        walls.setdefault("panda_g", []).append(res.wall_time)
    for key, values in walls.items():
        out[key + "_wall"] = min(values)
        out[key + "_wall_median"] = statistics.median(values)
        out[key + "_rtf"] = duration / min(values)
    both = [a + b for a, b in zip(walls["paper_pid"], walls["paper_pid+oc"], strict=True)]
    out["paper_both_wall"] = min(both)
    out["paper_rtf"] = duration / min(both)  # the 20 s experiment: both controllers' runs
    return out


def plot_scaling(results: dict, path: Path, baseline: dict | None = None) -> None:
    """Log-log cost per step against the number of joints, with the kernels dashed (and the
    baseline run's steps dotted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chains = sorted((r["n"], r) for name, r in results.items() if name.startswith("planar-")
                    and name[7:].isdigit())
    n = np.array([c[0] for c in chains])
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    styles = (("pid_oc", "PID + OC step", "C0"), ("plant", f"plant step ({PLANT_SUBSTEPS} RK4)",
                                                  "C1"), ("pid", "PID step", "C2"))
    for key, label, color in styles:
        ax.loglog(n, [c[1][key] for c in chains], "o-", color=color, label=label)
        ax.loglog(n, [c[1]["kernel_" + key] for c in chains], "s--", color=color, alpha=0.6,
                  label=f"{label}: Pinocchio kernel")
    if baseline:
        old = sorted((r["n"], r) for name, r in baseline.items() if name.startswith("planar-")
                     and name[7:].isdigit())
        for key, label, color in styles:
            ax.loglog([c[0] for c in old], [c[1][key] for c in old], ":", color=color,
                      alpha=0.8, label=f"{label}: baseline run")
    for name in BUILTINS:
        if name in results:
            r = results[name]
            ax.loglog([r["n"]], [r["pid_oc"]], "x", color="k")
            ax.annotate(name, (r["n"], r["pid_oc"]), textcoords="offset points", xytext=(4, 4),
                        fontsize=7)
    ticks = [2, 3, 5, 7, 10, 20, 50]
    ax.set_xticks(ticks, [str(t) for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("number of joints n (planar chains; built-ins marked x, PID + OC)")
    ax.set_ylabel("time per control period [µs]")
    ax.set_title("Cost per 1 ms period against arm size (minimum over repeats)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6.5, loc="upper left", ncol=2 if baseline else 1)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _print_table(results: dict) -> None:
    head = (f"{'arm':<12}{'n':>3}{'rec':>5}  {'PID':>8}{'kern':>7}{'x':>6}  {'PID+OC':>8}"
            f"{'kern':>7}{'x':>6}  {'plant':>8}{'kern':>7}{'x':>6}  {'loop x':>7}")
    print(head)
    print("-" * len(head))
    for name, r in results.items():
        rec = f"{r['samples']}{'*' if r['recording'] != 'completed' else ''}"
        print(f"{name:<12}{r['n']:>3}{rec:>5}"
              f"  {r['pid']:8.1f}{r['kernel_pid']:7.1f}{r['pid_ratio']:6.1f}"
              f"  {r['pid_oc']:8.1f}{r['kernel_pid_oc']:7.1f}{r['pid_oc_ratio']:6.1f}"
              f"  {r['plant']:8.1f}{r['kernel_plant']:7.1f}{r['plant_ratio']:6.1f}"
              f"  {r['loop_ratio']:7.2f}")
    print("times in µs per 1 ms period (minimum over repeats); kern = the raw Pinocchio calls "
          "of the step;\nx = step / kernel; loop x = (PID+OC + plant) / (their kernels); plant = "
          f"Plant.step with {PLANT_SUBSTEPS} RK4 substeps; rec = recorded closed-loop samples "
          "replayed (* the loop went unstable after them)")


def _print_comparison(results: dict, baseline: dict) -> None:
    print("\nagainst the baseline run (µs per step, baseline -> now, speed-up)")
    print(f"{'arm':<12}{'PID':>22}{'PID+OC':>24}{'plant':>24}")
    for name, r in results.items():
        if name not in baseline:
            continue
        b = baseline[name]
        cells = [f"{b[k]:7.1f} ->{r[k]:7.1f} {b[k] / r[k]:4.1f}x" for k in ("pid", "pid_oc",
                                                                              "plant")]
        print(f"{name:<12}" + "".join(f"{c:>24}" for c in cells))


TASK_ARMS = ("panda", "kinova")
"""Arms of the ``--task`` period table."""


def _forced_backend(backend: str, make: Callable[[], Any]) -> Any:
    """``make()`` with ``OCR_BACKEND`` set to ``backend`` (the registry's controllers read it)."""
    saved = os.environ.get("OCR_BACKEND")
    os.environ["OCR_BACKEND"] = backend
    try:
        return make()
    finally:
        if saved is None:
            os.environ.pop("OCR_BACKEND")
        else:
            os.environ["OCR_BACKEND"] = saved


def task_periods(kind: str, samples: int, repeats: int) -> dict:
    """The period [µs] of pid+g+oc on an orientation or pose task (and on the position task, for
    reference), Python against compiled and the same Pinocchio calls from C++, per arm of
    :data:`TASK_ARMS`, on a recorded closed loop
    (the compiled controller and plant) about the start pose: a 1 cm circle in the first and
    last world axes and a 0.1 rad turn about a tilted axis, each at 1 rad/s."""
    from ocr.control.compiled import _target_arrays
    from ocr.control.controller_type import BuildContext
    from ocr.control.registry import build_controller
    from ocr.kinematics.tasks import OrientationTask, PoseTask, PositionTask
    from ocr.kinematics.tasks.targets import OrientationTarget, PoseTarget

    out: dict = {}
    for name, task_kind in ((a, k) for a in TASK_ARMS for k in ("position", kind)):
        robot = load_robot(name)
        task = {"position": PositionTask, "orientation": OrientationTask,
                "pose": PoseTask}[task_kind](robot)
        held = PoseTask(robot).hold(robot.q_home)
        axis = np.array([0.3, 1.0, -0.2]) / np.linalg.norm([0.3, 1.0, -0.2])

        def target(t: float, held=held, axis=axis, task_kind=task_kind) -> Any:
            c, s = np.cos(t), np.sin(t)
            rotation = pin.exp3(0.1 * s * axis) @ held.rotation
            omega = 0.1 * c * axis
            if task_kind == "position":
                return Target(held.x + 0.01 * np.array([c - 1.0, 0.0, s]),
                              0.01 * np.array([-s, 0.0, c]))
            if task_kind == "orientation":
                return OrientationTarget(rotation, omega)
            return PoseTarget(held.x + 0.01 * np.array([c - 1.0, 0.0, s]),
                              0.01 * np.array([-s, 0.0, c]), None, rotation, omega)

        context = BuildContext(task=task)
        def make(robot=robot, context=context) -> Any:
            return build_controller(robot, {"type": "pid+g+oc"}, context)

        py, cc = (_forced_backend(b, make) for b in ("python", "compiled"))
        res = simulate(Plant(robot.model, PLANT_SUBSTEPS), cc, target, (samples - 1) * 1e-3,
                       robot.q_home, task=task)
        rows = [(tk, q, v, tau, target(tk))
                for tk, q, v, tau in zip(res.t.tolist(), res.q, res.v, res.tau, strict=True)]
        compiled = cc._compiled
        native = compiled.native
        packed = compiled.pack(cc.state)  # the recording's last state, for the bare C++ step
        inputs = [(q, v, *(np.array(a) for a in _target_arrays(compiled._kind, tgt,
                                                                compiled._target)))
                  for _, q, v, _, tgt in rows]
        outputs = (np.empty(compiled._sizes[0]), np.empty(compiled._sizes[1]),
                   np.empty(robot.nv, dtype=bool))

        def cpp_step(native=native, inputs=inputs, packed=packed, outputs=outputs):
            step = native.step
            for q, v, value, rate in inputs:
                step(q, v, value, rate, packed, 100, *outputs)

        def replay(ctrl, rows=rows):
            def run():
                ctrl.reset()
                step = ctrl.step
                for tk, q, v, _, tgt in rows:
                    step(tk, q, v, tgt)
            return run

        def cpp_kernel(native=native, rows=rows):
            kernel = native.kernel
            for _, q, v, tau, _ in rows:
                kernel(q, v, tau, 1)

        t = per_sample({"python": replay(py), "compiled": replay(cc), "step_cpp": cpp_step,
                        "kernel_cpp": cpp_kernel}, len(rows), repeats)
        t.update(n=robot.nv, m=task.m, samples=len(rows), speedup=t["python"] / t["compiled"],
                 kernel_ratio=t["compiled"] / t["kernel_cpp"], status=res.status)
        out[f"{name} {task_kind}"] = t
    return out


def _schemes_main(quick: bool, json_path: str | None) -> int:
    """``--schemes``: the whole compiled run per sensitivity scheme only."""
    from bench_schemes import (
        ARMS,
        print_scheme_periods,
        print_scheme_runs,
        scheme_periods,
        scheme_runs,
    )

    duration, repeats = (1.0, 2) if quick else (2.0, 7)
    samples, period_repeats = (100, 5) if quick else (300, 15)
    info = machine_info()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    report = {"machine": info,
              "periods": {a: scheme_periods(a, samples, period_repeats) for a in ARMS},
              "schemes": {a: scheme_runs(a, duration, repeats) for a in ARMS}}
    print_scheme_periods(report["periods"], samples, period_repeats)
    print_scheme_runs(report["schemes"], duration)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if json_path:
        Path(json_path).write_text(json.dumps(report, indent=2, default=float) + "\n")
    return 0


def _task_main(kind: str, quick: bool, json_path: str | None) -> int:
    """``--task``: the period table of pid+g+oc on the task only."""
    samples, repeats = (200, 3) if quick else (1000, 7)
    info = machine_info()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    periods = task_periods(kind, samples, repeats)
    print(f"\ncontrol period of pid+g+oc on the {kind} task: Python against compiled (µs per "
          f"1 ms period, minimum over {repeats} repeats of {samples} samples; C++ step = "
          "OptimalPeriod.step called bare (no Python wrapper); C++ kernel = the same Pinocchio "
          "calls from C++)")
    print(f"{'arm, task':<19}{'n':>3}{'m':>3}  {'python':>8}{'compiled':>10}{'speed-up':>10}"
          f"{'C++ step':>10}{'C++ kern':>10}{'x kern':>8}")
    for name, b in periods.items():
        print(f"{name:<19}{b['n']:>3}{b['m']:>3}  {b['python']:8.1f}{b['compiled']:10.2f}"
              f"{b['speedup']:10.1f}{b['step_cpp']:10.2f}{b['kernel_cpp']:10.2f}"
              f"{b['kernel_ratio']:8.2f}")
    load = os.getloadavg()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in load)}")
    if json_path:
        Path(json_path).write_text(json.dumps({"machine": info, "task": kind, "load": load,
                                               "periods": periods}, indent=2, default=float)
                                   + "\n")
        print(f"numbers written to {json_path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmarks; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer samples and repeats, 2 s experiments (under a minute)")
    parser.add_argument("--json", metavar="FILE", help="also write every number as JSON")
    parser.add_argument("--plot", metavar="PNG",
                        help="scaling plot (default docs/images/perf_scaling.png in a full run; "
                        "a quick run writes one only when asked)")
    parser.add_argument("--no-plot", action="store_true", help="skip the plot")
    parser.add_argument("--baseline", metavar="FILE",
                        help="JSON of an earlier run (e.g. of the unoptimised tree) to compare "
                        "with, in the table and the plot")
    parser.add_argument("--task", choices=("orientation", "pose"),
                        help="only the control period of pid+g+oc on this task (panda, kinova)")
    parser.add_argument("--schemes", action="store_true",
                        help="only the whole compiled run per sensitivity scheme (paper-arm, "
                        "panda; scripts/bench_schemes.py)")
    args = parser.parse_args(argv)
    quick = args.quick
    if args.task:
        return _task_main(args.task, quick, args.json)
    if args.schemes:
        return _schemes_main(quick, args.json)
    samples, repeats = (60, 3) if quick else (300, 9)
    fd_samples, fd_repeats = (10, 2) if quick else (50, 3)
    duration = 2.0 if quick else 20.0

    info = machine_info()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    print(f"mode: {'quick' if quick else 'full'} ({samples} samples x {repeats} repeats per "
          f"timing; experiments {duration:g} s)\n")
    from ocr.backend import describe

    print(describe())
    report: dict = {"machine": info, "mode": "quick" if quick else "full", "arms": {},
                    "sensitivities": {}, "plant_backends": {}, "period_backends": {},
                    "backend": describe()}
    with tempfile.TemporaryDirectory() as tmp:
        arms = [(name, load_robot(name)) for name in BUILTINS]
        arms += [(f"planar-{n}", chain_robot(n, Path(tmp))) for n in CHAINS]
        for name, robot in arms:
            rec = record(robot, samples)
            report["arms"][name] = time_robot(robot, rec, samples, repeats)
            if name in BUILTINS:
                backends = plant_backends(robot, rec, samples, repeats)
                if backends is not None:
                    report["plant_backends"][name] = backends
                periods = period_backends(robot, rec, samples, repeats)
                if periods is not None:
                    report["period_backends"][name] = periods
            if not (quick and robot.nv > 10):
                report["sensitivities"][name] = sensitivity_schemes(robot, rec, fd_samples,
                                                                    fd_repeats)
    _print_table(report["arms"])

    print("\nsensitivities: analytic RK4 against finite differences of the RK4 step map "
          f"(τ_o frozen; {fd_samples} samples)")
    print(f"{'arm':<12}{'n':>3}  {'rk4 µs':>9}{'FD µs':>11}{'speed-up':>10}"
          f"{'rel dS_q':>11}{'rel dS_v':>11}")
    for name, s in report["sensitivities"].items():
        print(f"{name:<12}{report['arms'][name]['n']:>3}  {s['rk4']:9.1f}"
              f"{s['finite-difference']:11.1f}{s['speedup']:10.1f}{s['rel_diff_S_q']:11.1e}"
              f"{s['rel_diff_S_v']:11.1e}")

    if report["plant_backends"]:
        print(f"\nplant period, {PLANT_SUBSTEPS} RK4 substeps: Python against compiled (µs per "
              f"1 ms period; C++ kernel = the {4 * PLANT_SUBSTEPS} aba calls from C++)")
        print(f"{'arm':<12}{'n':>3}  {'python':>8}{'compiled':>10}{'speed-up':>10}"
              f"{'C++ kern':>10}{'x kern':>8}")
        for name, b in report["plant_backends"].items():
            print(f"{name:<12}{report['arms'][name]['n']:>3}  {b['python']:8.1f}"
                  f"{b['compiled']:10.2f}{b['speedup']:10.1f}{b['kernel_cpp']:10.2f}"
                  f"{b['kernel_ratio']:8.2f}")
    else:
        print(f"\nplant period, Python against compiled: skipped ({describe()})")

    if report["period_backends"]:
        print("\ncontrol period: Python against compiled (µs per 1 ms period; C++ kernel = the "
              "same Pinocchio calls from C++); loop = compiled controller + compiled plant "
              f"({PLANT_SUBSTEPS} substeps) against both C++ kernels")
        print(f"{'arm':<12}{'n':>3}  {'controller':<10}{'python':>8}{'compiled':>10}"
              f"{'speed-up':>10}{'C++ kern':>10}{'x kern':>8}{'loop':>8}{'loop kern':>11}"
              f"{'x kern':>8}")
        for name, by in report["period_backends"].items():
            for ctrl, b in by.items():
                print(f"{name:<12}{report['arms'][name]['n']:>3}  {ctrl:<10}{b['python']:8.1f}"
                      f"{b['compiled']:10.2f}{b['speedup']:10.1f}{b['kernel_cpp']:10.2f}"
                      f"{b['kernel_ratio']:8.2f}{b['loop']:8.2f}{b['loop_kernel_cpp']:11.2f}"
                      f"{b['loop_ratio']:8.2f}")

    rtf = report["real_time"] = real_time_factors(duration, 1 if quick else 3)
    print(f"\nreal-time factors ({duration:g} s simulated at 1 kHz, one core, best of "
          f"{rtf['repeats']} runs)")
    print(f"  paper experiment: pid {rtf['paper_pid_rtf']:.1f}x, pid+oc "
          f"{rtf['paper_pid+oc_rtf']:.1f}x, both controllers {rtf['paper_rtf']:.1f}x "
          f"({rtf['paper_both_wall']:.2f} s of simulation; run_experiment "
          f"{rtf['paper_total_wall']:.2f} s with set-up)")
    print(f"  panda circle (pid+oc, plant {rtf['panda_substeps']} substeps): "
          f"{rtf['panda_rtf']:.1f}x ({rtf['panda_wall']:.2f} s, {rtf['panda_status']}); "
          f"pid+g+oc {rtf['panda_g_rtf']:.1f}x ({rtf['panda_g_wall']:.2f} s, "
          f"{rtf['panda_g_status']})")
    if report["plant_backends"]:
        py = report["real_time_python"] = real_time_factors(duration, 1 if quick else 3,
                                                            backend="python")
        print("  the same with OCR_BACKEND=python (Python plant): paper both controllers "
              f"{py['paper_rtf']:.1f}x (compiled {rtf['paper_rtf'] / py['paper_rtf']:.2f}"
              f"x that), panda {py['panda_rtf']:.1f}x ({rtf['panda_rtf'] / py['panda_rtf']:.2f}"
              f"x), panda pid+g+oc {py['panda_g_rtf']:.1f}x "
              f"({rtf['panda_g_rtf'] / py['panda_g_rtf']:.2f}x)")

    if report["period_backends"]:
        from bench_run import print_whole_runs, whole_runs

        run_duration = 1.0 if quick else 5.0
        report["whole_runs"] = {name: whole_runs(name, run_duration, 1 if quick else 3)
                                for name in ("paper-arm", "panda")}
        print_whole_runs(report["whole_runs"], run_duration)
        from bench_run import pose_runs, print_pose_runs

        report["pose_runs"] = {name: pose_runs(name, run_duration, 1 if quick else 3)
                               for name in ("panda",)}
        print_pose_runs(report["pose_runs"], run_duration)

    arms, sens = report["arms"], report["sensitivities"]
    checks = {
        "paper-arm loop within 2.5x kernel": arms["paper-arm"]["loop_ratio"] <= 2.5,
        "panda loop within 2.5x kernel": arms["panda"]["loop_ratio"] <= 2.5,
        "paper experiment >= 50x real time": rtf["paper_rtf"] >= TARGETS["paper_rtf"],
        "panda circle >= 10x real time": rtf["panda_rtf"] >= TARGETS["panda_rtf"],
        "analytic >= 5x faster than FD at 7 dof":
            sens.get("panda", {}).get("speedup", 0.0) >= TARGETS["fd_speedup_7dof"],
    }
    periods, py_rtf = report["period_backends"], report.get("real_time_python")
    if periods and py_rtf:
        paper_each = min(rtf["paper_pid_rtf"], rtf["paper_pid+oc_rtf"])
        checks.update({
            "issue 21: panda pid+g+oc >= 15x the Python backend":
                rtf["panda_g_rtf"] / py_rtf["panda_g_rtf"] >= 15.0,
            "issue 21: panda pid+g+oc >= 20x real time": rtf["panda_g_rtf"] >= 20.0,
            "issue 21: paper experiment >= 100x real time per controller": paper_each >= 100.0,
            "issue 21: closed-loop period <= 1.5x its C++ kernel (paper-arm, panda)": all(
                report["whole_runs"][a][c]["kernel_ratio"] <= 1.5 for a in ("paper-arm", "panda")
                for c in ("pid+oc", "pid+g+oc")),
        })
    report["targets"] = checks
    print("\ntargets: " + "; ".join(f"{k}: {'met' if ok else 'NOT met'}"
                                    for k, ok in checks.items()))
    baseline = None
    if args.baseline:
        base = json.loads(Path(args.baseline).read_text())
        baseline = base["arms"]
        _print_comparison(arms, baseline)
        old = base["real_time"]
        print(f"  real-time factors, baseline -> now: paper both {old['paper_rtf']:.1f}x -> "
              f"{rtf['paper_rtf']:.1f}x, paper pid+oc {old['paper_pid+oc_rtf']:.1f}x -> "
              f"{rtf['paper_pid+oc_rtf']:.1f}x, panda {old['panda_rtf']:.1f}x -> "
              f"{rtf['panda_rtf']:.1f}x")
        report["baseline"] = {"file": args.baseline, "machine": base["machine"]}
    plot = args.plot or (None if quick else str(ROOT / "docs/images/perf_scaling.png"))
    if plot and not args.no_plot:
        plot_scaling(arms, Path(plot), baseline)
        print(f"plot written to {plot}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=float) + "\n")
        print(f"numbers written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
