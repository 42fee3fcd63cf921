"""Experiment configuration files: validation, merging of shared gains, bundled paper config."""

from __future__ import annotations

import numpy as np
import pytest

from ocr.exceptions import ConfigError
from ocr.experiments.config import load_config, parse_config
from ocr.experiments.presets import paper_config
from ocr.experiments.runner import build_robot, initial_configuration

MINIMAL = """
[robot]
name = "paper-arm"
[[controllers]]
type = "pid"
"""


def test_paper_config_holds_the_paper_tables():
    config = paper_config()
    assert config.duration == 20.0 and config.robot["q0_deg"] == [-90, 0]
    pid, oc = config.controllers
    assert (pid["type"], oc["type"]) == ("pid", "pid+oc")
    for ctrl in (pid, oc):  # Table 3 shared by both
        assert ctrl["kp"] == [600.0, 900.0] and ctrl["kd"] == [90.0, 90.0]
        assert ctrl["ki"] == [-4.8, -4.8]
    assert oc["k_o"] == [17.0, 4.0] and oc["alpha"] == [17.0, 4.0]
    assert oc["gamma"] == [0.3, 0.5] and "k_o" not in pid
    robot = build_robot(config)
    q0 = initial_configuration(robot, config.robot)
    np.testing.assert_allclose(q0, np.radians([-90.0, 0.0]))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (MINIMAL + "\n[contrl]\nsample_time = 0.001\n", "did you mean 'control'"),
        (MINIMAL.replace('type = "pid"', 'type = "pid"\nkpp = 3'), "did you mean 'kp'"),
        (MINIMAL + "\n[plant]\nmismatch = {mas = 0.2}\n", "did you mean 'mass'"),
        (MINIMAL + '\n[[controllers]]\ntype = "pid"\n', "distinct name"),
        ("[experiment]\nduration = 1\n", "[robot] needs name"),
        (MINIMAL + "\n[experiment]\nduration = -1\n", "positive"),
        ("[robot\nname = 1", "not valid TOML"),
        (MINIMAL + '\n[control]\nsample_time = "fast"\n', "must be a number"),
        (MINIMAL + '\n[control]\ntorque_limit = true\n', "must be a number or a list"),
        (MINIMAL.replace('type = "pid"', 'type = "pid"\nkp = ["a", 1]'), "kp"),
        (MINIMAL + '\n[plant]\nsubsteps = 2.5\n', "whole number"),
        (MINIMAL + '\n[plant]\nencoder = {velocity_from_positions = 1}\n', "true or false"),
        (MINIMAL.replace('name = "paper-arm"', 'name = "paper-arm"\nlock = 3'), "lock"),
    ],
)
def test_invalid_configs_are_refused_with_a_hint(text, message):
    with pytest.raises(ConfigError) as info:
        parse_config(text, source="t.toml")
    assert message in str(info.value) and "\n" not in str(info.value)


def test_q0_validation():
    config = parse_config(MINIMAL.replace('name = "paper-arm"',
                                          'name = "paper-arm"\nq0 = [0.1]'))
    with pytest.raises(ConfigError, match="2 finite joint values"):
        initial_configuration(build_robot(config), config.robot)


def test_relative_urdf_path_resolves_against_the_config_folder(tmp_path):
    (tmp_path / "arm.urdf").write_text(
        (paper_config().robot and __import__("pathlib").Path(__file__).resolve().parents[1]
         / "robots" / "paper_arm.urdf").read_text())
    path = tmp_path / "exp.toml"
    path.write_text(MINIMAL.replace('name = "paper-arm"', 'path = "arm.urdf"'))
    config = load_config(path)
    assert config.robot_ref == str(tmp_path / "arm.urdf")
    assert build_robot(config).nv == 2


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "nope.toml")
