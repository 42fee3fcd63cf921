"""One home per piece of knowledge: the controller registry, the experiment schema, the robot
reference, the effective configuration, and the one-way layering of the package."""

from __future__ import annotations

import ast
import json
import subprocess
import sys

import pytest
from conftest import REPO, robot

from ocr.cli import main
from ocr.control.registry import CONTROLLERS, controller_type
from ocr.exceptions import ConfigError, RobotError
from ocr.experiments.config import parse_config
from ocr.experiments.results import robot_ref_of
from ocr.experiments.schema import SCHEMA, default
from ocr.robots import RobotRef, is_urdf_path
from ocr.studies.study_file import parse_study

# Layers, bottom up: a module may import its own layer and the ones below, never above. The
# package's face (ocr/__init__.py) hands names on lazily and is not a layer.
LAYERS = [
    {"exceptions", "keys", "lifecycle", "numerics", "safe_paths", "tables", "_version",
     "__init__", "backend", "_native", "_native_info"},
    {"robots"},
    {"kinematics"},
    {"control"},
    {"sim"},
    {"checks", "experiments"},
    {"studies", "viz"},
    {"cli"},
]


def _layer(module: str) -> int:
    for i, names in enumerate(LAYERS):
        if module in names:
            return i
    raise AssertionError(f"ocr.{module} is in no layer of this test; add it to LAYERS")


def test_imports_only_go_down_the_layers():
    offenders = []
    for path in sorted((REPO / "ocr").rglob("*.py")):
        parts = path.relative_to(REPO / "ocr").with_suffix("").parts
        if parts == ("__init__",):
            continue
        own = _layer(parts[0])
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                if name.startswith("ocr.") and _layer(name.split(".")[1]) > own:
                    offenders.append(f"{path.relative_to(REPO)} imports {name}")
    assert not offenders, "upward imports:\n" + "\n".join(offenders)


def test_the_configuration_docs_are_generated_from_the_schema():
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "config_docs.py"), "--check"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_every_registered_type_is_accepted_and_documented(capsys):
    assert main(["controllers"]) == 0
    listing = capsys.readouterr().out
    for name, ctype in CONTROLLERS.items():
        assert name in listing
        config = parse_config(f'[robot]\nname = "paper-arm"\n[[controllers]]\ntype = "{name}"\n')
        assert config.controllers[0]["type"] == name
        assert ctype.description and ctype.keys
    assert main(["controllers", "pid+oc", "--robot", "paper-arm"]) == 0
    text = capsys.readouterr().out
    assert "gamma_units" in text and "on paper-arm" in text


def test_unknown_types_and_keys_are_one_line_errors_with_a_suggestion():
    with pytest.raises(ConfigError, match="did you mean 'pid\\+oc'"):
        controller_type("pid+0c")
    with pytest.raises(ConfigError, match=r"\[controllers #1\].*did you mean 'ik_gain'"):
        parse_config('[robot]\nname = "paper-arm"\n[[controllers]]\ntype = "ik+pd"\nik_gan = 1\n',
                     source="x.toml")
    with pytest.raises(ConfigError, match="unknown key 'ik_gain' in \\[controllers #1\\]"):
        parse_config('[robot]\nname = "paper-arm"\n[[controllers]]\ntype = "pid"\nik_gain = 1\n')


def test_a_bad_gain_names_the_file_and_the_controller(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[robot]\nname = "paper-arm"\n[optimal]\ngamma = [1.0, 2.0, 3.0]\n'
                    '[[controllers]]\ntype = "pid+oc"\nname = "mine"\n')
    code = subprocess.run([sys.executable, "-m", "ocr.cli", "run", str(path), "--out",
                           str(tmp_path / "o"), "--quiet"], capture_output=True, text=True)
    assert code.returncode == 2
    assert str(path) in code.stderr and "'mine'" in code.stderr and "gamma" in code.stderr
    assert "Traceback" not in code.stderr and code.stderr.count("\n") == 1


def test_defaults_come_from_the_schema():
    assert default("control.sample_time") == 1e-3
    assert default("experiment.duration") == 10.0
    assert all(k.kind for table in SCHEMA.values() for k in table)


def test_the_results_config_records_what_ran_and_reruns_identically(tmp_path):
    first = tmp_path / "first"
    assert main(["run", "planar-3dof", "--duration", "0.3", "--controller", "pid+oc,osc",
                 "--out", str(first), "--quiet", "--no-plots"]) == 0
    text = (first / "config.toml").read_text()
    config = parse_config(text, source="config.toml")
    oc = config.controllers[0]
    assert {"kp", "kd", "ki", "joint_damping", "k_o", "update", "time_constant",
            "null_stiffness"} <= set(oc)
    assert config.plant["substeps"] == 2 and config.control["sample_time"] == 1e-3
    assert config.robot["frame"] == "tip" and config.robot["axes"] == "xz"
    second = tmp_path / "second"
    assert main(["run", str(first / "config.toml"), "--out", str(second), "--quiet",
                 "--no-plots"]) == 0

    def numbers(folder):
        summary = json.loads((folder / "summary.json").read_text())["controllers"]
        for entry in summary.values():
            entry.pop("wall_time")
            entry.pop("real_time_factor")
        return summary

    assert numbers(first) == numbers(second)


def test_robot_ref_round_trips_and_reloads_the_same_robot(tmp_path):
    ref = RobotRef.create("panda", axes="xz", gravity=(0.0, 0.0, -9.0))
    again = RobotRef.from_table(ref.to_table())
    assert again == ref
    arm = ref.load()
    resolved = ref.resolved(arm)
    assert resolved.frame == arm.frame and dict(resolved.lock)  # Panda's fingers
    assert RobotRef.from_table(resolved.to_table()).load().nv == arm.nv == 7
    urdf = REPO / "tests" / "data" / "mixed_joints.urdf"
    assert RobotRef.create(str(urdf)).is_path and not RobotRef.create("panda").is_path
    assert is_urdf_path("arm.urdf") and is_urdf_path("some/arm") and not is_urdf_path("kinova")
    with pytest.raises(RobotError, match="3-vector"):
        RobotRef.create("panda", gravity=(1.0, 2.0))


def test_saved_metadata_gives_the_robot_back_old_and_new():
    new = {"robot": {"name": "panda", "frame": "panda_hand_tcp", "axes": "xyz",
                     "lock": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}}}
    assert robot_ref_of(new).load().nv == 7
    legacy = {"robot": "paper-arm", "frame": "tip", "axes": "xz", "lock": {}, "locked": []}
    assert robot_ref_of(legacy).load().nv == robot("paper-arm").nv


def test_study_keys_are_checked_against_the_schema():
    with pytest.raises(ConfigError, match="\\[robot\\]; did you mean 'name'"):
        parse_study('base = "paper"\n[grid]\n"robot.nme" = ["panda"]\n')
    with pytest.raises(ConfigError, match="did you mean 'sample_time'"):
        parse_study('base = "paper"\n[grid]\n"control.sample_tim" = [0.001]\n')


def test_plant_options_must_fit_the_engine():
    from ocr.experiments.factory import make_plant

    arm = robot("paper-arm")
    with pytest.raises(ConfigError, match="pinocchio engine"):
        make_plant(arm, {"engine": "mujoco", "joint_limits": {}})
    with pytest.raises(ConfigError, match="engine = \"mujoco\""):
        make_plant(arm, {"mujoco": {"joint_limits": False}})
    with pytest.raises(ConfigError, match="one of 'pinocchio', 'mujoco'"):
        parse_config('[robot]\nname = "paper-arm"\n[plant]\nengine = "bullet"\n')


def test_run_on_the_mujoco_plant_from_the_command_line(tmp_path):
    out = tmp_path / "mj"
    assert main(["run", "panda", "--plant", "mujoco", "--duration", "0.3", "--controller",
                 "pid+g", "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert 'engine = "mujoco"' in (out / "config.toml").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["pid+g"]["status"] == "completed"


def test_the_public_face_loads_lazily_and_completely():
    code = ("import sys, ocr\n"
            "assert 'pinocchio' not in sys.modules, 'import ocr loaded pinocchio'\n"
            "for name in ocr.__all__:\n"
            "    getattr(ocr, name)\n"
            "assert set(ocr.__all__) - {'OcrError', '__version__'} == set(ocr._LAZY)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize(("kind", "key", "power"), [("pid", "kp", 2), ("pid", "kd", 1),
                                                    ("osc", "kp", 2), ("ik+pd", "ik_gain", 1),
                                                    ("pid+oc", "time_constant", -1)])
def test_a_gain_scale_scales_the_main_gains_from_the_arm_defaults(kind, key, power):
    import numpy as np

    study = parse_study(f'base = {{robot = {{name = "planar-3dof"}}}}\n[grid]\n'
                        f'controller = ["{kind}"]\n"controller.gain_scale" = [1.0, 3.0]\n')
    one, three = (parse_config(r.config_text).controllers[0] for r in study.runs())
    np.testing.assert_allclose(np.asarray(three[key]), 3.0**power * np.asarray(one[key]))
    defaults = CONTROLLERS[kind].effective(robot("planar-3dof"), {})
    np.testing.assert_allclose(np.asarray(one[key]), np.asarray(defaults[key]))


def test_every_public_function_has_type_hints():
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        from type_hints import missing_hints
    finally:
        sys.path.pop(0)
    missing, counted = missing_hints(REPO / "ocr")
    assert counted > 500 and not missing, "\n".join(missing)


@pytest.mark.parametrize(("tables", "where"), [
    ('[trajectory]\ntype = "circle"\nradius = -1\n', "[trajectory]"),
    ("[plant]\nmismatch = {mass = 2.0}\n", "[plant]"),
    ("[plant]\nfriction = {viscous = -2.0}\n", "[plant]"),
    ('[[controllers]]\ntype = "pid"\nkp = [1.0, 2.0, 3.0]\n', "controller 'pid'"),
])
def test_every_config_error_names_the_file_and_the_table(tables, where, tmp_path):
    from ocr.experiments.config import load_config
    from ocr.experiments.runner import run_experiment

    path = tmp_path / "bad.toml"
    path.write_text(f'[robot]\nname = "paper-arm"\n{tables}')
    from ocr.exceptions import OcrError

    with pytest.raises(OcrError) as info:
        run_experiment(load_config(path), duration=0.01)
    assert str(info.value).startswith(str(path)) and where in str(info.value)


def test_no_tracked_file_holds_merge_conflict_markers():
    """A merge left ``<<<<<<<``/``>>>>>>>`` lines in CHANGELOG.md once; nothing checked for it."""
    paths = [p for p in REPO.iterdir() if p.is_file()]
    for folder in ("ocr", "tests", "docs", "scripts", "robots", ".ci"):
        paths += [p for p in (REPO / folder).rglob("*") if p.is_file()]
    marked = []
    for path in paths:
        if path.suffix not in {".py", ".md", ".toml", ".txt", ".urdf", ".sh", ""}:
            continue
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (UnicodeDecodeError, OSError):
            continue
        if any(line.startswith(("<<<<<<< ", ">>>>>>> ")) for line in lines):
            marked.append(str(path.relative_to(REPO)))
    assert not marked, f"merge conflict markers in {marked}"
