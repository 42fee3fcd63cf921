"""Figures of a short PID and PID + on-line optimal control run."""

from __future__ import annotations

import subprocess
import sys
from functools import cache

import numpy as np
import pytest
from conftest import REPO, robot

from ocr.control import CartesianPID, OnlineOptimalController, OptimalGains, PIDGains, Target
from ocr.exceptions import ResultsError
from ocr.experiments.plots import plot_all, plot_path, plot_torque_composition, plot_torques
from ocr.kinematics import TaskKinematics
from ocr.sim import Plant, simulate

PNG = b"\x89PNG\r\n\x1a\n"


def _traj(t: float) -> Target:
    return Target(np.array([0.15, 0.1 * np.sin(t) - 0.1]), np.array([0.0, 0.1 * np.cos(t)]))


@cache
def runs():
    """1 s of the paper's PID and PID + OC on the paper arm (computed once)."""
    arm = robot("paper-arm")
    kin = TaskKinematics(arm)
    pid = PIDGains.create(2, [600, 900], 90, -4.8)
    oc_gains = OptimalGains.create(2, 2, [17, 4], [17, 4], [0.3, 0.5])
    q0 = np.radians([-90.0, 0.0])
    out = {}
    for controller in (CartesianPID(arm, pid, torque_limit=3.5),
                       OnlineOptimalController(arm, pid, oc_gains, torque_limit=3.5)):
        out[controller.name] = simulate(Plant(arm.model), controller, _traj, 1.0, q0,
                                        task_position=kin.position)
    return out


def _is_png(path) -> bool:
    return path.read_bytes()[:8] == PNG and path.stat().st_size > 10_000


@pytest.mark.slow
def test_plot_all_writes_the_figures(tmp_path):
    results = runs()
    assert set(results) == {"pid", "pid+oc"}
    assert np.any(results["pid+oc"].tau_o != 0) and not np.any(results["pid"].tau_o != 0)
    written = plot_all(results, "xz", robot("paper-arm").joint_names, tmp_path / "fig",
                       bound=3.5)
    names = sorted(p.name for p in written)
    assert names == ["composition_pid_oc.png", "errors.png", "path.png", "torques.png"]
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == names
    for path in written:
        assert _is_png(path), path.name


def test_short_and_one_axis_runs_plot(tmp_path):
    full = runs()["pid+oc"]
    short = type(full)(**{**vars(full), **{k: getattr(full, k)[:300] for k in (
        "t", "q", "v", "x", "x_d", "xd_d", "e", "edot", "tau", "tau_task", "tau_o",
        "saturated", "cost")}, "status": "interrupted"})
    one_axis = type(full)(**{**vars(full), "x": full.x[:, :1], "x_d": full.x_d[:, :1]})
    assert _is_png(plot_path({"pid+oc": short, "pid": runs()["pid"]}, "xz", tmp_path / "a.png"))
    assert _is_png(plot_path({"pid+oc": one_axis}, "x", tmp_path / "b.png"))
    assert _is_png(plot_torques({"pid+oc": short}, ["j1", "j2"], tmp_path / "c.png",
                                bound=[3.5, 2.0]))
    assert _is_png(plot_torque_composition(short, ["j1", "j2"], tmp_path / "d.png"))


def test_plot_errors_are_ocr_errors(tmp_path):
    full = runs()["pid"]
    empty = type(full)(**{**vars(full), **{k: getattr(full, k)[:0] for k in ("t", "x", "x_d")}})
    with pytest.raises(ResultsError, match="empty"):
        plot_path({"pid": empty}, "xz", tmp_path / "a.png")
    with pytest.raises(ResultsError, match="axes"):
        plot_path({"pid": full}, "xyz", tmp_path / "a.png")
    with pytest.raises(ResultsError, match="joint"):
        plot_torques({"pid": full}, ["j1"], tmp_path / "a.png")
    with pytest.raises(ResultsError, match="bound"):
        plot_torques({"pid": full}, ["j1", "j2"], tmp_path / "a.png", bound=[1.0, 2.0, 3.0])
    assert not (tmp_path / "a.png").exists()


def test_importing_plots_does_not_load_matplotlib():
    code = ("import sys, ocr.experiments.plots, ocr.experiments.results; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, check=True)
    assert out.stdout.strip() == "False"
