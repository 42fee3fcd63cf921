"""Summaries, comparison tables and the atomic results folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import robot

from ocr.control import CartesianPID, PIDGains, Target
from ocr.exceptions import ResultsError
from ocr.experiments import results as results_mod
from ocr.experiments.report import comparison_table, detail_table, format_ratio
from ocr.experiments.results import read_results, read_summary, safe_names, write_results
from ocr.experiments.summary import second_half, summarize
from ocr.kinematics import TaskKinematics
from ocr.sim import Plant, SimResult, simulate

SERIES = ("t", "q", "v", "x", "x_d", "xd_d", "e", "edot", "tau", "tau_task", "tau_o",
          "saturated", "cost")
JOINTS = ["joint1", "joint2"]


def make_result(rng: np.random.Generator, k: int = 101, *, name: str = "pid", scale: float = 1.0,
                duration: float = 2.0, status: str = "completed", nq: int = 2) -> SimResult:
    """A crafted two-joint, two-axis run with random series."""
    x_d = rng.normal(size=(k, 2))
    return SimResult(
        controller=name, t=np.linspace(0.0, duration, k), q=rng.normal(size=(k, nq)),
        v=rng.normal(size=(k, 2)), x=x_d - scale * rng.normal(size=(k, 2)), x_d=x_d,
        xd_d=rng.normal(size=(k, 2)), e=rng.normal(size=(k, 2)), edot=rng.normal(size=(k, 2)),
        tau=rng.normal(size=(k, 2)), tau_task=rng.normal(size=(k, 2)),
        tau_o=rng.normal(size=(k, 2)), saturated=rng.random((k, 2)) < 0.3,
        cost=rng.random(k), wall_time=0.25, status=status,
        message="" if status == "completed" else f"run {status}",
        meta={"robot": "paper-arm", "gains": {"kp": [600.0, 900.0]}, "axes": "xz"})


def assert_same(a: SimResult, b: SimResult) -> None:
    for key in SERIES:
        va, vb = getattr(a, key), getattr(b, key)
        assert va.dtype == vb.dtype, key
        assert va.shape == vb.shape, key
        np.testing.assert_array_equal(va, vb, err_msg=key)
    assert (a.controller, a.status, a.message, a.meta) == (b.controller, b.status, b.message,
                                                            b.meta)
    assert a.wall_time == b.wall_time


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def leftovers(parent: Path) -> list[str]:
    return [p.name for p in parent.iterdir() if p.name.startswith(".ocr-")]


# --------------------------------------------------------------------------- summaries


def test_summary_matches_numpy(rng):
    res = make_result(rng, k=201, duration=3.0)
    s = summarize(res, "xz").to_dict()
    json.dumps(s, allow_nan=False)  # plain, strict JSON
    err = res.x_d - res.x
    half = res.t >= res.t[-1] / 2
    for i, axis in enumerate("xz"):
        e = s["error"][axis]
        assert e["rms"] == pytest.approx(np.sqrt(np.mean(err[:, i] ** 2)))
        assert e["max"] == pytest.approx(np.max(np.abs(err[:, i])))
        assert e["rms_second_half"] == pytest.approx(np.sqrt(np.mean(err[half, i] ** 2)))
        assert e["max_second_half"] == pytest.approx(np.max(np.abs(err[half, i])))
        assert isinstance(e["rms"], float)
    np.testing.assert_allclose(s["torque_rms"], np.sqrt(np.mean(res.tau ** 2, axis=0)))
    np.testing.assert_allclose(s["torque_peak"], np.max(np.abs(res.tau), axis=0))
    np.testing.assert_allclose(s["saturation_fraction"], np.mean(res.saturated, axis=0))
    assert s["saturation_any"] == pytest.approx(np.mean(np.any(res.saturated, axis=1)))
    np.testing.assert_array_equal(s["tau_o_final"], res.tau_o[-1])
    assert s["real_time_factor"] == pytest.approx(3.0 / 0.25)
    assert (s["status"], s["samples"], s["duration"]) == ("completed", 201, pytest.approx(3.0))


def test_summary_uses_true_error_not_measured(rng):
    res = make_result(rng)
    res.e = 1e3 * np.ones_like(res.e)  # what the controller saw: must not matter
    assert summarize(res, "xz").error["x"].max == pytest.approx(
        np.max(np.abs(res.x_d[:, 0] - res.x[:, 0])))


def test_second_half_includes_midpoint_and_excludes_transient(rng):
    res = make_result(rng, k=5, duration=2.0)  # t = 0, .5, 1, 1.5, 2
    res.x = res.x_d - np.array([[9.0, 1.0], [9.0, 1.0], [2.0, 1.0], [2.0, 1.0], [2.0, 1.0]])
    np.testing.assert_array_equal(second_half(res.t), [False, False, True, True, True])
    s = summarize(res, "xz").to_dict()["error"]
    assert s["x"]["rms_second_half"] == pytest.approx(2.0)
    assert s["x"]["max_second_half"] == pytest.approx(2.0)
    assert s["x"]["max"] == pytest.approx(9.0)
    assert s["x"]["rms"] == pytest.approx(np.sqrt((2 * 81 + 3 * 4) / 5))


def test_saturation_fraction(rng):
    res = make_result(rng, k=10)
    res.saturated = np.zeros((10, 2), dtype=bool)
    res.saturated[[0, 1, 2], 0] = True
    res.saturated[[2, 7], 1] = True
    s = summarize(res, "xz").to_dict()
    assert s["saturation_fraction"] == pytest.approx([0.3, 0.2])
    assert s["saturation_any"] == pytest.approx(0.4)


def test_summary_of_empty_and_bad_axes(rng):
    empty = make_result(rng, k=0, status="interrupted")
    s = summarize(empty, "xz").to_dict()
    json.dumps(s, allow_nan=False)
    assert s["error"]["x"]["rms"] is None and s["samples"] == 0 and s["status"] == "interrupted"
    with pytest.raises(ResultsError, match="axes"):
        summarize(make_result(rng), "xyz")


def test_comparison_table_ratio(rng):
    pid = make_result(rng, name="pid")
    oc = make_result(rng, name="pid+oc")
    oc.x = oc.x_d - (pid.x_d - pid.x) / 4.0  # errors four times smaller
    summaries = {"pid": summarize(pid, "xz"), "pid+oc": summarize(oc, "xz")}
    table = comparison_table(summaries, "xz")
    assert "vs pid" in table and "sat [%]" in table
    assert max(len(line) for line in table.splitlines()) <= 100
    row = [line for line in table.splitlines() if line.startswith("pid+oc")][-1]
    assert row.split()[-1] == "4.00x"
    assert f"{1e3 * summaries['pid+oc'].worst_rms_second_half:.3f}" in row
    detail = detail_table(summaries, "xz")
    assert f"{1e3 * summaries['pid+oc'].error['z'].rms:.3f}" in detail
    with pytest.raises(ResultsError):
        comparison_table({}, "xz")


def test_a_run_that_did_not_complete_gets_no_ratio(rng):
    """A diverged run's early samples are no score: a dash, never an improvement."""
    pid = make_result(rng, name="pid")
    oc = make_result(rng, name="pid+oc", status="diverged")
    oc.x = oc.x_d - (pid.x_d - pid.x) / 1e6
    summaries = {"pid": summarize(pid, "xz"), "pid+oc": summarize(oc, "xz")}
    assert format_ratio(summaries["pid"], summaries["pid+oc"], "worst_rms_second_half") == "-"
    row = [line for line in comparison_table(summaries, "xz").splitlines()
           if line.startswith("pid+oc")][0]
    assert row.split()[-1] == "-" and "diverged" in row


@pytest.mark.parametrize(("factor", "text"), [(4.0, "4.00x"), (250.0, "250x"),
                                              (3.8e15, "3.8e+15x")])
def test_large_ratios_are_readable(rng, factor, text):
    pid = make_result(rng, name="pid")
    oc = make_result(rng, name="pid+oc")
    oc.x = oc.x_d - (pid.x_d - pid.x) / factor
    assert format_ratio(summarize(pid, "xz"), summarize(oc, "xz"),
                        "worst_rms_second_half") == text


# --------------------------------------------------------------------------- results folder


def test_round_trip_and_layout(tmp_path, rng):
    runs = {"pid": make_result(rng, name="pid"), "pid+oc": make_result(rng, name="pid+oc")}
    runs["pid"].cost = runs["pid"].cost.astype(np.float32)  # dtypes are kept
    out = write_results(tmp_path / "run", runs, axes="xz", joint_names=JOINTS,
                        config_text="[robot]\nname = 'paper-arm'\n",
                        extra_files={"figures/path.png": b"\x89PNG fake"})
    back = read_results(out)
    assert list(back) == ["pid", "pid+oc"]
    for name, res in runs.items():
        assert_same(res, back[name])
    names = {p.name for p in out.iterdir()}
    assert names == {"pid.npz", "pid.csv", "pid_oc.npz", "pid_oc.csv", "summary.json",
                     "config.toml", "figures"}
    assert (out / "figures" / "path.png").read_bytes() == b"\x89PNG fake"
    summary = read_summary(out)
    assert summary["files"]["pid+oc"] == {"npz": "pid_oc.npz", "csv": "pid_oc.csv"}
    assert summary["joints"] == JOINTS and summary["axes"] == "xz"
    assert summary["controllers"]["pid+oc"] == json.loads(json.dumps(
        summarize(runs["pid+oc"], "xz").to_dict()))
    assert summary["units"]["error"] == "m" and summary["partial"] == []
    header = (out / "pid_oc.csv").read_text().splitlines()[0].split(",")
    assert header == (["t", "q_joint1", "q_joint2", "v_joint1", "v_joint2", "x_x", "x_z",
                       "x_d_x", "x_d_z", "e_x", "e_z"]
                      + [f"{p}_{j}" for p in ("tau", "tau_task", "tau_o", "saturated")
                         for j in JOINTS] + ["cost"])
    data = np.loadtxt(out / "pid_oc.csv", delimiter=",", skiprows=1)
    res = runs["pid+oc"]
    np.testing.assert_array_equal(data[:, 0], res.t)
    np.testing.assert_array_equal(data[:, 5:7], res.x)
    np.testing.assert_array_equal(data[:, 17:19], res.saturated)
    np.testing.assert_array_equal(data[:, -1], res.cost)
    assert leftovers(tmp_path) == []


def test_refuses_to_overwrite_then_overwrites(tmp_path, rng):
    out = write_results(tmp_path / "run", {"pid": make_result(rng)}, axes="xz",
                        joint_names=JOINTS)
    before = snapshot(out)
    newer = {"pid+oc": make_result(rng, name="pid+oc")}
    with pytest.raises(ResultsError, match="--overwrite") as info:
        write_results(out, newer, axes="xz", joint_names=JOINTS)
    assert "\n" not in str(info.value)
    assert snapshot(out) == before
    write_results(out, newer, axes="xz", joint_names=JOINTS, overwrite=True)
    back = read_results(out)
    assert list(back) == ["pid+oc"]
    assert_same(back["pid+oc"], newer["pid+oc"])
    assert not (out / "pid.npz").exists()
    assert leftovers(tmp_path) == []


def test_empty_folder_is_used_foreign_folder_and_file_are_refused(tmp_path, rng):
    (tmp_path / "empty").mkdir()
    write_results(tmp_path / "empty", {"pid": make_result(rng)}, axes="xz", joint_names=JOINTS)
    assert (tmp_path / "empty" / "pid.npz").exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    with pytest.raises(ResultsError, match="not an ocr results folder"):
        write_results(tmp_path / "mine", {"pid": make_result(rng)}, axes="xz",
                      joint_names=JOINTS, overwrite=True)
    assert snapshot(tmp_path / "mine") == {"thesis.tex": b"precious"}
    (tmp_path / "file").write_text("x")
    with pytest.raises(ResultsError, match="not a folder"):
        write_results(tmp_path / "file", {"pid": make_result(rng)}, axes="xz",
                      joint_names=JOINTS, overwrite=True)
    assert (tmp_path / "file").read_text() == "x"


@pytest.mark.parametrize("error, expected", [(OSError("disk full"), ResultsError),
                                             (RuntimeError("boom"), RuntimeError)])
def test_failure_mid_write_leaves_nothing(tmp_path, rng, monkeypatch, error, expected):
    runs = {"pid": make_result(rng), "pid+oc": make_result(rng, name="pid+oc")}
    real_savez, calls = np.savez, []

    def failing_savez(path, **arrays):
        calls.append(path)
        if len(calls) == 2:  # the first run is already on disk in the staging folder
            raise error
        return real_savez(path, **arrays)

    monkeypatch.setattr(np, "savez", failing_savez)
    with pytest.raises(expected):
        write_results(tmp_path / "new", runs, axes="xz", joint_names=JOINTS)
    assert not (tmp_path / "new").exists()
    assert leftovers(tmp_path) == []

    monkeypatch.setattr(np, "savez", real_savez)
    old = write_results(tmp_path / "old", {"pid": make_result(rng)}, axes="xz",
                        joint_names=JOINTS)
    before = snapshot(old)
    calls.clear()
    monkeypatch.setattr(np, "savez", failing_savez)
    with pytest.raises(expected):
        write_results(old, runs, axes="xz", joint_names=JOINTS, overwrite=True)
    assert snapshot(old) == before
    assert leftovers(tmp_path) == []


def test_failed_final_rename_restores_old(tmp_path, rng, monkeypatch):
    old = write_results(tmp_path / "old", {"pid": make_result(rng)}, axes="xz",
                        joint_names=JOINTS)
    before = snapshot(old)
    real_replace, calls = os.replace, []

    def flaky_replace(src, dst):
        calls.append((src, dst))
        if len(calls) == 2:  # old moved aside, then the new folder fails to move in
            raise OSError("rename failed")
        return real_replace(src, dst)

    monkeypatch.setattr(results_mod.os, "replace", flaky_replace)
    with pytest.raises(ResultsError, match="cannot write"):
        write_results(old, {"pid+oc": make_result(rng)}, axes="xz", joint_names=JOINTS,
                      overwrite=True)
    assert snapshot(old) == before
    assert leftovers(tmp_path) == []


def test_interrupted_run_round_trips(tmp_path):
    arm = robot("paper-arm")
    kin = TaskKinematics(arm)

    def traj(t):
        return Target(np.array([0.15, 0.1 * np.sin(t) - 0.1]), np.array([0.0, 0.1 * np.cos(t)]))

    def interrupt(k, steps):
        if k > 500:
            raise KeyboardInterrupt

    pid = CartesianPID(arm, PIDGains.create(2, [600, 900], 90, -4.8), torque_limit=3.5)
    res = simulate(Plant(arm.model), pid, traj, 1.0, np.radians([-90.0, 0.0]),
                   task_position=kin.position, progress=interrupt)
    assert res.status == "interrupted" and 0 < len(res.t) < 1001
    res.meta = {"robot": "paper-arm", "q0": np.radians([-90.0, 0.0])}
    empty = SimResult(controller="pid+oc", status="diverged", message="ran away",
                      **{k: v[:0] for k, v in vars(res).items() if k in SERIES})
    out = write_results(tmp_path / "run", {"pid": res, "pid+oc": empty}, axes="xz",
                        joint_names=list(arm.joint_names))
    back = read_results(out)
    res.meta = {"robot": "paper-arm", "q0": list(np.radians([-90.0, 0.0]))}  # stored as JSON
    assert_same(res, back["pid"])
    assert_same(empty, back["pid+oc"])
    assert read_summary(out)["controllers"]["pid"]["status"] == "interrupted"


def test_read_errors_are_one_line(tmp_path, rng):
    with pytest.raises(ResultsError, match="does not exist"):
        read_results(tmp_path / "missing")
    (tmp_path / "plain").mkdir()
    with pytest.raises(ResultsError, match="summary.json"):
        read_results(tmp_path / "plain")
    out = write_results(tmp_path / "run", {"pid+oc": make_result(rng)}, axes="xz",
                        joint_names=JOINTS)
    (out / "pid_oc.npz").write_bytes(b"not a zip file\nat all")
    with pytest.raises(ResultsError, match="corrupt") as info:
        read_results(out)
    assert "\n" not in str(info.value)
    (out / "summary.json").write_text("{ truncated")
    with pytest.raises(ResultsError, match="summary.json") as info:
        read_results(out)
    assert "\n" not in str(info.value)


def test_bad_inputs_are_refused(tmp_path, rng):
    run = {"pid": make_result(rng)}
    with pytest.raises(ResultsError, match="joint"):
        write_results(tmp_path / "a", run, axes="xz", joint_names=["j1"])
    with pytest.raises(ResultsError, match="axes"):
        write_results(tmp_path / "a", run, axes="x", joint_names=JOINTS)
    with pytest.raises(ResultsError, match="extra file"):
        write_results(tmp_path / "a", run, axes="xz", joint_names=JOINTS,
                      extra_files={"../escape.txt": b""})
    with pytest.raises(ResultsError, match="extra file"):
        write_results(tmp_path / "a", run, axes="xz", joint_names=JOINTS,
                      extra_files={"summary.json": b"{}"})
    bad_meta = make_result(rng)
    bad_meta.meta = {"model": object()}
    with pytest.raises(ResultsError, match="meta"):
        write_results(tmp_path / "a", {"pid": bad_meta}, axes="xz", joint_names=JOINTS)
    with pytest.raises(ResultsError, match="no results"):
        write_results(tmp_path / "a", {}, axes="xz", joint_names=JOINTS)
    assert not (tmp_path / "a").exists() and leftovers(tmp_path) == []


def test_safe_names_are_distinct():
    names = ["pid+oc", "pid_oc", "PID+OC", "summary", "", "a/b"]
    stems = safe_names(names)
    assert stems["pid+oc"] == "pid_oc"
    assert len({s.lower() for s in stems.values()}) == len(names)
    assert all(s and "/" not in s and s.lower() not in ("summary", "config")
               for s in stems.values())


def test_csv_of_configuration_with_more_coordinates_than_joints(tmp_path, rng):
    res = make_result(rng, k=7, nq=3)  # e.g. a continuous joint stored as (cos, sin)
    out = write_results(tmp_path / "run", {"arm": res}, axes="xz", joint_names=JOINTS)
    header = (out / "arm.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "q_0", "q_1", "q_2", "v_joint1", "v_joint2"]
    data = np.loadtxt(out / "arm.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 1:4], res.q)
    np.testing.assert_array_equal(data[:, header.index("e_x")], res.e[:, 0])
    assert_same(read_results(out)["arm"], res)
