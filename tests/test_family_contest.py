"""scripts/family_contest.py's ``--set``: a variant of pid+g+oc's defaults, run in the same rows
as the baselines (docs/comparison.md, "The guard's window")."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest
import tomllib
from conftest import REPO

from ocr.studies import parse_study


def _module():
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        spec = importlib.util.spec_from_file_location("family_contest",
                                                      REPO / "scripts" / "family_contest.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(REPO / "scripts"))


def test_settings_are_read_as_toml_values():
    fc = _module()
    assert fc._settings(["guard_window=1.5", "pd_shape=full", "guard=false",
                         'null_metric="identity"']) == {
        "guard_window": 1.5, "pd_shape": "full", "guard": False, "null_metric": "identity"}
    for bad in ("guard_window", "=1.5"):
        with pytest.raises(ValueError, match="KEY=VALUE"):
            fc._settings([bad])


def test_a_setting_reaches_pid_g_oc_only_and_keeps_its_name():
    fc = _module()
    text = fc.study_text(["random-11"], 1.0, ["pid+g+oc", "pid"], ["nominal"],
                         {"guard_window": 1.5})
    study = parse_study(text, source="family")
    runs = {s.controller: tomllib.loads(s.config_text)["controllers"][0] for s in study.runs()}
    assert set(runs) == {"pid+g+oc", "pid"}
    assert runs["pid+g+oc"]["guard_window"] == 1.5
    assert "guard_window" not in runs["pid"]


def test_a_malformed_setting_is_one_line_and_exit_code_2():
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "family_contest.py"),
                           "--set", "guard_window"], capture_output=True, text=True)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.count("\n") == 1 and "KEY=VALUE" in done.stderr
    assert "Traceback" not in done.stderr


def test_an_unknown_setting_is_refused_before_the_study_is_written(tmp_path):
    out = tmp_path / "family"
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "family_contest.py"),
                           "--start", "11", "--count", "1", "--duration", "0.1",
                           "--controllers", "pid+g+oc", "--plants", "nominal", "--quiet",
                           "--set", "nonsense=1", "--out", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "unknown key 'nonsense'" in done.stderr and "Traceback" not in done.stderr
    assert not (out / "study.toml").exists()  # a rerun would have reused it


def test_a_setting_the_gains_refuse_fails_the_command_in_one_line(tmp_path):
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "family_contest.py"),
                           "--start", "11", "--count", "1", "--duration", "0.1",
                           "--controllers", "pid+g+oc", "--plants", "nominal", "--quiet",
                           "--set", "guard_window=0", "--workers", "1",
                           "--out", str(tmp_path / "family")], capture_output=True, text=True)
    assert done.returncode == 1, done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("family_contest:")]
    assert len(lines) == 1 and "guard_window must be positive" in lines[0], done.stderr
