"""What the reports and the command line say: run warnings (limits, saturation), units by joint
type, the run header's plant, one spelling of booleans, one "did you mean", one duration
message, negative numbers after options, and ``--controller`` with a configuration file."""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import DATA, REPO

from ocr.cli import main
from ocr.cli.study_commands import summary_table
from ocr.exceptions import UnknownRobotError
from ocr.experiments import plots
from ocr.experiments.config import tomllib
from ocr.experiments.factory import describe_plant
from ocr.experiments.flags import LIMIT_TOLERANCE, SATURATION_WARNING
from ocr.experiments.report import comparison_table
from ocr.experiments.results import read_summary, write_results
from ocr.experiments.summary import summarize
from ocr.keys import suggest
from ocr.robots.joints import JointInfo, JointLimit
from ocr.robots.registry import get_spec
from ocr.sim import SimResult


def _error(capsys) -> str:
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err  # one line, no traceback
    assert lines[0].startswith("ocr: error: ")
    return lines[0]


def test_one_did_you_mean_helper_builds_every_suggestion():
    sources = [p for p in (REPO / "ocr").rglob("*.py")
               if "get_close_matches" in p.read_text(encoding="utf-8")]
    assert [p.relative_to(REPO).as_posix() for p in sources] == ["ocr/keys.py"]
    with pytest.raises(UnknownRobotError, match=r"did you mean 'panda'"):
        get_spec("pnda")
    with pytest.raises(UnknownRobotError, match=r"run `ocr robots` for the list"):
        get_spec("zzzzzz")
    assert suggest("kpp", ["kp", "kd"]) == "did you mean 'kp'?"
    assert suggest("zz", ["kp", "kd"], "its keys") == "its keys: kd, kp"


def test_controllers_spell_booleans_and_strings_as_a_file_does(capsys):
    assert main(["controllers", "pid+oc", "--robot", "planar-3dof"]) == 0
    out = capsys.readouterr().out
    assert not re.search(r"\b(True|False)\b", out), out
    ramp = next(line for line in out.splitlines() if line.startswith("ramp "))
    assert ramp.split()[2:4] == ["true", "true"]  # default, then on the arm
    update = next(line for line in out.splitlines() if line.startswith("update "))
    assert update.split()[2:4] == ['"gauss-newton"', '"gauss-newton"']


DURATION = "must be a positive number of seconds (e.g. 2), got "


@pytest.mark.parametrize("argv", [["run", "paper-arm"], ["reproduce"],
                                  ["sweep", "paper-vs-redundant"]])
@pytest.mark.parametrize("value", ["-1", "0", "nan"])
def test_every_bad_duration_gets_the_same_words(argv, value, tmp_path, capsys):
    assert main([*argv, "--duration", value, "--out", str(tmp_path / "o")]) == 2
    assert _error(capsys) == f"ocr: error: --duration {DURATION}{value}"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["-1", "0"])
def test_a_files_bad_duration_gets_the_same_words(value, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(f'[experiment]\nduration = {value}\n[robot]\nname = "paper-arm"\n'
                    '[[controllers]]\ntype = "pid"\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert _error(capsys).endswith(f"{path}: experiment.duration {DURATION}{value}")


@pytest.mark.parametrize("q0", [["--q0", "-0.1,1.2"], ["--q0", "-0.1", "1.2"], ["--q0=-0.1,1.2"]])
@pytest.mark.parametrize("gravity", [["--gravity", "0", "0", "-5"], ["--gravity", "0,0,-5"],
                                     ["--gravity", "-0,0,-5"]])
def test_negative_numbers_after_q0_and_gravity_parse(q0, gravity, tmp_path):
    out = tmp_path / "r"
    assert main(["run", *q0, *gravity, "paper-arm", "--controller", "pid", "--duration", "0.02",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    robot = tomllib.loads((out / "config.toml").read_text())["robot"]
    assert robot["q0"] == [-0.1, 1.2] and robot["gravity"] == [0.0, 0.0, -5.0]


def test_a_negative_single_number_in_exponent_form_reaches_the_check(tmp_path, capsys):
    assert main(["run", "paper-arm", "--torque-limit", "-1e3", "--out", str(tmp_path)]) == 2
    assert "torque limit" in _error(capsys)  # ocr's own message, not argparse's
    assert main(["verify", "paper-arm", "--q0", "-0.1", "--samples", "1"]) == 2
    assert "--q0 '-0.1' needs 2 numbers (finite)" in _error(capsys)


TWO_CONTROLLERS = """[experiment]
name = "two"
duration = 0.05
[robot]
name = "paper-arm"
[pid]
kp = [400.0, 400.0]
[trajectory]
type = "paper"
[[controllers]]
name = "plain"
type = "pid"
[[controllers]]
name = "gradient"
type = "pid+oc"
update = "gradient"
"""


def _ran(out) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    tables = tomllib.loads((out / "config.toml").read_text())["controllers"]
    assert list(summary["controllers"]) == [t["name"] for t in tables]
    return {t["name"]: t for t in tables}


@pytest.mark.parametrize(("words", "names"), [("plain", ["plain"]), ("pid+oc", ["gradient"]),
                                              ("gradient,plain", ["gradient", "plain"])])
def test_controller_with_a_file_selects_among_its_controllers(words, names, tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(TWO_CONTROLLERS)
    out = tmp_path / "r"
    assert main(["run", str(path), "--controller", words, "--out", str(out), "--quiet",
                 "--no-plots"]) == 0
    ran = _ran(out)
    assert list(ran) == names
    if "gradient" in ran:
        assert ran["gradient"]["update"] == "gradient"  # the file's gains, not the defaults


def test_controller_with_a_file_adds_a_type_it_lacks_with_its_defaults(tmp_path, capsys):
    path = tmp_path / "two.toml"
    path.write_text(TWO_CONTROLLERS)
    out = tmp_path / "r"
    assert main(["run", str(path), "--controller", "plain,osc,pid+g", "--out", str(out),
                 "--quiet", "--no-plots"]) == 0
    ran = _ran(out)
    assert list(ran) == ["plain", "osc", "pid+g"]
    assert ran["pid+g"]["kp"] == [400.0, 400.0]  # the file's shared [pid] table
    err = capsys.readouterr().err
    assert "osc: not in" in err and "added with its type's defaults" in err


def test_controller_with_a_file_refuses_an_unknown_name(tmp_path, capsys):
    path = tmp_path / "two.toml"
    path.write_text(TWO_CONTROLLERS)
    assert main(["run", str(path), "--controller", "plian", "--out", str(tmp_path / "r")]) == 2
    line = _error(capsys)
    assert "'plian' is neither a controller of" in line and "plain (pid), gradient (pid+oc)" in line
    assert "did you mean 'plain'?" in line
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("option", [["--trajectory", "circle"], ["--q0", "0,1"],
                                    ["--sample-time", "0.002"], ["--frame", "tip"]])
def test_arm_options_with_a_file_are_refused_not_ignored(option, tmp_path, capsys):
    path = tmp_path / "two.toml"
    path.write_text(TWO_CONTROLLERS)
    assert main(["run", str(path), *option, "--out", str(tmp_path / "r")]) == 2
    assert f"{option[0]} sets up the default experiment of an arm" in _error(capsys)


@pytest.mark.parametrize(("engine", "plant"), [
    (None, "plant: pinocchio (ocr's ABA, RK4, 2 substeps)"),
    ("mujoco", "plant: mujoco (RK4, 2 substeps, URDF joint limits)")])
def test_the_run_header_names_the_plant(engine, plant, tmp_path, capsys):
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    assert main(["run", "paper-arm", "--controller", "pid", "--duration", "0.02", "--out",
                 str(tmp_path / "r"), "--quiet", "--no-plots",
                 *(["--plant", engine] if engine else [])]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("paper-arm: paper-arm, axes xz")
    assert lines[1] == plant


def test_the_run_header_names_the_plant_options():
    text = describe_plant({"substeps": 1, "friction": {"viscous": 0.1}, "urdf_damping": True,
                           "mismatch": {"mass": 0.1}, "joint_limits": {"stiffness": 1e3}})
    assert text == "pinocchio (ocr's ABA, RK4, 1 substep, end stops, mismatch, friction, URDF " \
        "damping)"


# --------------------------------------------------------------------------- run warnings


def _run(k: int = 11, q_last: float = 0.0, q_peak: float = 0.0, saturated: int = 0):
    """A crafted 2-joint run: joint2 moves from 0 to ``q_last``, through ``q_peak`` at t = 0.5;
    ``saturated`` of its k samples have joint1 at its bound."""
    t = np.linspace(0.0, 1.0, k)
    q = np.zeros((k, 2))
    q[:, 1] = np.linspace(0.0, q_last, k)
    q[k // 2, 1] = q_peak
    sat = np.zeros((k, 2), dtype=bool)
    sat[:saturated, 0] = True
    z = np.zeros((k, 2))
    return SimResult(controller="pid", t=t, q=q, v=z, x=z, x_d=z, xd_d=z, e=z, edot=z, tau=z,
                     tau_task=z, tau_o=z, saturated=sat, cost=np.zeros(k), wall_time=0.1)


def _joints():
    return JointInfo(("j1", "j2"), ("revolute", "prismatic"),
                     (JointLimit("j1", 0, -1.0, 1.0, "revolute"),
                      JointLimit("j2", 1, -0.5, 0.5, "prismatic")))


def test_a_run_past_a_limit_at_its_end_says_so():
    s = summarize(_run(q_last=-0.62), "xz", _joints())
    assert [(e.joint, e.limit, e.bound, e.unit) for e in s.ended_past_limits] == \
        [("j2", "lower", -0.5, "m")]
    assert s.ended_past_limits[0].by == pytest.approx(0.12)
    assert s.max_limit_excess == s.ended_past_limits[0]
    assert s.flags == ["past-limits", "ended-past-limits"]
    assert s.warnings == ["ended past a joint limit: j2 at -0.620 m, 0.120 m below its lower "
                          "limit -0.500 m"]
    table = comparison_table({"pid": s}, "xz", joints=_joints())
    assert "completed, past limits" in table.splitlines()[2]
    assert "warning: pid: ended past a joint limit: j2 at -0.620 m" in table
    assert "tau_rms [N m or N]" in table


def test_an_excursion_past_a_limit_is_reported_with_its_time():
    s = summarize(_run(q_last=0.2, q_peak=0.8), "xz", _joints())
    assert s.ended_past_limits == []
    worst = s.max_limit_excess
    assert (worst.joint, worst.limit, worst.time) == ("j2", "upper", 0.5)
    assert worst.by == pytest.approx(0.3)
    assert s.flags == ["past-limits"]
    assert s.warnings == ["went past a joint limit, most at t = 0.50 s: j2 at 0.800 m, 0.300 m "
                          "above its upper limit 0.500 m"]


@pytest.mark.parametrize(("q_last", "saturated", "flags"), [
    (-0.5009, 0, []),                    # within the 1e-3 tolerance
    (-0.5011, 0, ["past-limits", "ended-past-limits"]),
    (0.0, 2, []),                        # 2 of 11 samples: 18 %
    (0.0, 3, ["saturated"]),             # 3 of 11: 27 %, from 20 %
])
def test_the_thresholds_are_the_stated_ones(q_last, saturated, flags):
    assert (LIMIT_TOLERANCE, SATURATION_WARNING) == (1e-3, 0.2)
    s = summarize(_run(q_last=q_last, saturated=saturated), "xz", _joints())
    assert s.flags == flags and len(s.warnings) == len([f for f in flags if f != "past-limits"])


def test_without_the_joints_limits_are_not_checked_and_saturation_still_is():
    s = summarize(_run(q_last=-3.0, saturated=11), "xz")
    assert s.ended_past_limits is None and s.max_limit_excess is None
    assert s.flags == ["saturated"]
    assert s.warnings == ["saturated 100.0 % of the time (some joint at its torque bound; "
                          "reported from 20 %)"]


def test_summary_json_records_the_warnings_and_the_thresholds(tmp_path):
    out = write_results(tmp_path / "r", {"pid": _run(q_last=-0.62, saturated=5)}, axes="xz",
                        joint_names=["j1", "j2"], joint_info=_joints())
    summary = read_summary(out)
    entry = summary["controllers"]["pid"]
    assert entry["ended_past_limits"] == [{"joint": "j2", "limit": "lower", "bound": -0.5,
                                           "position": -0.62, "by": pytest.approx(0.12),
                                           "unit": "m", "time": 1.0}]
    assert entry["max_limit_excess"]["joint"] == "j2"
    assert entry["saturation_any"] == pytest.approx(5 / 11)
    assert entry["flags"] == ["past-limits", "ended-past-limits", "saturated"]
    assert len(entry["warnings"]) == 2
    assert summary["warnings"] == [f"pid: {w}" for w in entry["warnings"]]
    assert summary["thresholds"] == {"limit_tolerance": 1e-3, "saturation_warning": 0.2}
    assert summary["units"]["joints"]["j2"] == {"position": "m", "velocity": "m/s",
                                                "torque": "N"}
    assert summary["units"]["torque"] == "N m or N" and summary["units"]["limit"] == "rad or m"


def test_ocr_run_reports_a_run_that_ended_past_a_limit_and_saturated(tmp_path, capsys):
    """The paper arm started beyond joint2's upper limit (pi), held there with a weak motor."""
    out = tmp_path / "r"
    assert main(["run", "paper-arm", "--controller", "pid", "--trajectory", "hold", "--q0",
                 "-0.5,3.2", "--torque-limit", "0.5", "--duration", "0.2", "--out", str(out),
                 "--quiet", "--no-plots"]) == 0
    text = capsys.readouterr().out
    row = next(line for line in text.splitlines() if line.startswith("pid "))
    assert "completed, past limits, saturated" in row
    assert "warning: pid: ended past a joint limit: joint2 at" in text
    assert "warning: pid: saturated" in text
    entry = json.loads((out / "summary.json").read_text())["controllers"]["pid"]
    assert entry["ended_past_limits"][0]["joint"] == "joint2"
    assert entry["flags"] == ["past-limits", "ended-past-limits", "saturated"]


# --------------------------------------------------------------------------- units by joint type


def test_inspect_shows_prismatic_joints_in_m_n_and_m_per_s(capsys):
    assert main(["inspect", str(DATA / "mixed_joints.urdf")]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()
            if line.startswith("j")}
    assert rows["j3"][1:] == ["PX", "-0.050", "0.100", "m", "50", "N", "1", "m/s", "0.5"]
    assert rows["j2"][4:9] == ["rad", "20", "N", "m", "3"] and rows["j2"][9] == "rad/s"


def test_run_tables_label_each_joint_in_its_unit(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(DATA / "mixed_joints.urdf"), "--controller", "pid", "--duration",
                 "0.05", "--detail", "--out", str(out), "--quiet", "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "tau_rms [N m or N]" in text and "limit margin [rad or m]" in text
    assert "self-motion [rad or m]" in text and "tau_rms [N m]" not in text
    units = {line.split()[1]: line.split()[4:-1] for line in text.splitlines()
             if line.startswith("pid ") and line.split()[1].startswith("j")}
    assert units["j3"] == ["N"] and units["j2"] == ["N", "m"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["units"]["joints"]["j3"] == {"position": "m", "velocity": "m/s",
                                                "torque": "N"}
    assert summary["units"]["joints"]["j1"]["torque"] == "N m"


def test_an_arm_of_revolute_joints_keeps_its_plain_labels(tmp_path, capsys):
    assert main(["run", "paper-arm", "--controller", "pid", "--duration", "0.02", "--detail",
                 "--out", str(tmp_path / "r"), "--quiet", "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "tau_rms [N m]" in text and "tau_peak [N m]" in text and "limit margin [rad]" in text
    assert "unit" not in text.split()


def test_torque_figures_label_prismatic_joints_in_newtons(monkeypatch, tmp_path):
    labels: list[str] = []

    def keep(fig, path):
        labels.extend(ax.get_ylabel() for ax in fig.axes)
        labels.extend(t.get_text() for ax in fig.axes if ax.get_legend()
                      for t in ax.get_legend().get_texts())
        return path

    monkeypatch.setattr(plots, "_save", keep)
    run = _run()
    run.tau_o = run.tau + 1.0
    plots.plot_torques({"pid": run}, ["j1", "j2"], tmp_path / "t.png", bound=[2.0, 50.0],
                       torque_units=["N m", "N"])
    plots.plot_torque_composition(run, ["j1", "j2"], tmp_path / "c.png", ["N m", "N"])
    assert labels.count("τ j1 [N m]") == 3 and labels.count("τ j2 [N]") == 3
    assert "bound ±50 N" in labels and "bound ±2 N m" in labels


def test_the_study_table_says_which_runs_were_past_limits_or_saturated():

    def row(controller, sample, margin, sat):
        return {"arm": "planar-3dof", "controller": controller, "sample": str(sample),
                "status": "completed", "rms_error": "0.01", "rms_error_2nd_half": "0.02",
                "tau_rms_max": "1.0", "saturation_fraction": sat, "limit_margin": margin}

    rows = [row("pid", 0, "0.3", "0.01"), row("pid+oc", 0, "-0.2", "0.76"),
            row("osc", 0, "-0.0005", "0.1"), row("osc", 1, "-0.01", "0.25")]
    study = SimpleNamespace(monte_carlo=SimpleNamespace(distributions=[]),
                            param_columns=["arm", "sample"])
    lines = summary_table(SimpleNamespace(study=study, rows=rows)).splitlines()
    by = {(line.split()[0], line.split()[1]): line for line in lines[2:]}
    assert "1 completed  " in by[("planar-3dof", "pid")]
    assert "1 completed, past limits, saturated  " in by[("planar-3dof", "pid+oc")]
    # Monte Carlo samples pooled: one within the 1e-3 tolerance and below 20 %, one not
    assert "2 completed, 1 past limits, 1 saturated  " in by[("planar-3dof", "osc")]


def test_controllers_on_an_arm_with_a_prismatic_joint_say_how_to_read_the_units(capsys):
    assert main(["controllers", "pid+g", "--robot", str(DATA / "mixed_joints.urdf")]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "prismatic joints (j3): read m for rad and N for N m in the units of their per-joint "
        "values")
    assert main(["controllers", "pid+g", "--robot", "paper-arm"]) == 0
    assert "prismatic" not in capsys.readouterr().out
