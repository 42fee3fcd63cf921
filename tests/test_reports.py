"""What the reports and the command line say: run warnings (limits, saturation), units by joint
type, the run header's plant, one spelling of booleans, one "did you mean", one duration
message, negative numbers after options, and ``--controller`` with a configuration file."""

from __future__ import annotations

import re

import pytest
from conftest import REPO

from ocr.cli import main
from ocr.exceptions import UnknownRobotError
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
    import tomllib

    out = tmp_path / "r"
    assert main(["run", *q0, *gravity, "paper-arm", "--controller", "pid", "--duration", "0.02",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    robot = tomllib.loads((out / "config.toml").read_text())["robot"]
    assert robot["q0"] == [-0.1, 1.2] and robot["gravity"] == [0.0, 0.0, -5.0]


def test_a_negative_single_number_in_exponent_form_reaches_the_check(tmp_path, capsys):
    assert main(["run", "paper-arm", "--torque-limit", "-1e3", "--out", str(tmp_path)]) == 2
    assert "torque limit" in _error(capsys)  # ocr's own message, not argparse's
    assert main(["verify", "paper-arm", "--q0", "-0.1", "--samples", "1"]) == 2
    assert "--q0 '-0.1' needs 2 finite numbers" in _error(capsys)
