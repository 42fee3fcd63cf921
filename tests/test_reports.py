"""What the reports and the command line say: run warnings (limits, saturation), units by joint
type, the run header's plant, one spelling of booleans, one "did you mean", one duration
message, negative numbers after options, and ``--controller`` with a configuration file."""

from __future__ import annotations

import json
import re

import pytest
from conftest import REPO

from ocr.cli import main
from ocr.exceptions import UnknownRobotError
from ocr.experiments.config import tomllib
from ocr.keys import suggest
from ocr.robots.registry import get_spec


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
    from ocr.experiments.factory import describe_plant

    text = describe_plant({"substeps": 1, "friction": {"viscous": 0.1}, "urdf_damping": True,
                           "mismatch": {"mass": 0.1}, "joint_limits": {"stiffness": 1e3}})
    assert text == "pinocchio (ocr's ABA, RK4, 1 substep, end stops, mismatch, friction, URDF " \
        "damping)"
