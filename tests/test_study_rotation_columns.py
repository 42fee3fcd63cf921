"""A study's CSV on a pose task carries the rotational axes' RMS and largest errors [rad] and
the rotation angle's; a position study's header is the one it always had."""

from __future__ import annotations

import csv
import math

import pytest

from ocr.experiments.runner import run_experiment
from ocr.studies.runner import METRIC_COLUMNS, ROTATION_COLUMNS, result_columns, run_study
from ocr.studies.study_file import parse_study

POSE = """
name = "pose-tiny"

[base.experiment]
duration = 0.04

[base.robot]
name = "ur5"
task = "pose"

[base.trajectory]
type = "circle"
radius = 0.02
plane = [0, 2]
omega = 1.0
orientation = { type = "hold" }

[grid]
controller = ["pid+g"]
"""

POSITION = """
name = "position-tiny"
base = "paper"

[overrides]
"experiment.duration" = 0.04

[grid]
controller = ["pid"]
"""


def test_position_study_header_is_unchanged():
    study = parse_study(POSITION, source="position.toml")
    header = result_columns(study)
    assert header == ["run_id", "index", *study.param_columns, *METRIC_COLUMNS]
    assert not set(ROTATION_COLUMNS) & set(header)


def test_pose_study_row_has_rotational_columns(tmp_path):
    study = parse_study(POSE, source="pose.toml")
    result = run_study(study, tmp_path, progress=False)
    with open(result.csv_path, newline="") as f:
        header = next(csv.reader(f))
    assert header == result_columns(study)
    at = header.index("max_z_2nd_half") + 1
    assert header[at:at + len(ROTATION_COLUMNS)] == list(ROTATION_COLUMNS)
    (row,) = result.rows
    assert row["status"] == "completed"
    # the same run outside the study: its summary's figures, to the digits the CSV keeps
    config = study.runs()[0].config()
    summary = next(iter(run_experiment(config).summaries.values()))
    for a in ("rx", "ry", "rz"):
        assert float(row[f"rms_{a}"]) == pytest.approx(summary.error[a].rms, rel=1e-12)
        assert float(row[f"max_{a}_2nd_half"]) == pytest.approx(
            summary.error[a].max_second_half, rel=1e-12)
    angle = summary.rotation_angle
    for column, value in (("rms_angle", angle.rms), ("max_angle", angle.max),
                          ("rms_angle_2nd_half", angle.rms_second_half),
                          ("max_angle_2nd_half", angle.max_second_half)):
        assert float(row[column]) == pytest.approx(value, rel=1e-12)
    # the angle bounds each axis and is bounded by their root sum of squares (RMS over time)
    rms = [float(row[f"rms_{a}"]) for a in ("rx", "ry", "rz")]
    assert max(rms) <= float(row["rms_angle"]) * (1 + 1e-9) + 1e-15
    assert float(row["rms_angle"]) <= math.sqrt(sum(r * r for r in rms)) * (1 + 1e-6) + 1e-15
    assert float(row["rms_angle"]) > 0.0


def test_gain_scale_on_a_pose_study_scales_the_pose_defaults():
    text = POSE.replace('controller = ["pid+g"]',
                        'controller = ["pid+g"]\n"controller.gain_scale" = [1.0, 2.0]')
    one, two = (run.config().controllers[0] for run in
                parse_study(text, source="pose.toml").runs())
    assert len(one["kp"]) == len(two["kp"]) == 6  # x y z rx ry rz, not the position task's 3
    assert two["kp"] == pytest.approx([4.0 * k for k in one["kp"]], rel=1e-12)
    assert two["kd"] == pytest.approx([2.0 * k for k in one["kd"]], rel=1e-12)
