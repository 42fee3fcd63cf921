"""Studies: expansion and run ids, validation messages, the resumable CSV, executors (in-process,
local processes, Dask) giving the same rows, and ``ocr sweep`` end to end."""

from __future__ import annotations

import csv

import pytest

from ocr.cli import main
from ocr.exceptions import ConfigError, ResultsError, TrajectoryError
from ocr.experiments.config import load_config, tomllib
from ocr.experiments.toml_writer import dumps_toml
from ocr.studies import runner
from ocr.studies.executors import DaskExecutor, ExecutorError, make_executor
from ocr.studies.runner import TIMING_COLUMNS, read_results, result_columns, run_study
from ocr.studies.study_file import bundled_studies, parse_study, resolve_study

TINY = """
name = "tiny"
base = "paper"

[overrides]
"experiment.duration" = 0.25
"plant.mismatch.mass" = 0.2

[grid]
controller = ["pid", "pid+oc"]

[monte_carlo]
samples = 2
"plant.mismatch.seed" = "sample-index"
"""


def deterministic(rows):
    """Rows without the machine-dependent columns, by run id."""
    return {r["run_id"]: {k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows}


@pytest.fixture(scope="module")
def tiny():
    return parse_study(TINY, source="tiny.toml")


@pytest.fixture(scope="module")
def reference(tiny, tmp_path_factory):
    """The tiny study run in this process."""
    return run_study(tiny, tmp_path_factory.mktemp("ref"), progress=False)


def test_grid_expansion_is_a_product_with_stable_ids():
    text = """
base = "paper"
[grid]
"optimal.gamma_scale" = [0.1, 1, 10]
controller = ["pid+oc", "osc"]
[[grid.arm]]
label = "two"
[[grid.arm]]
label = "three"
"robot.name" = "planar-3dof"
"robot.q0_deg" = [-90, 0, 0]
"optimal.gamma" = [0.3, 0.5, 0.5]
"""
    runs = parse_study(text).runs()
    assert len(runs) == 3 * 2 * 2
    assert len({r.run_id for r in runs}) == len(runs)
    assert [r.params["arm"] for r in runs[:2]] == ["two", "three"]  # the last key varies fastest
    assert [r.run_id for r in parse_study(text).runs()] == [r.run_id for r in runs]
    # gamma_scale multiplies the base gamma (per sample, from paper.toml) of pid+oc only
    gammas = {(r.params["optimal.gamma_scale"], r.params["arm"], r.controller):
              r.config().controllers[0].get("gamma") for r in runs}
    assert gammas[(10, "two", "pid+oc")] == pytest.approx([3.0, 5.0])
    assert gammas[(0.1, "three", "pid+oc")] == pytest.approx([0.03, 0.05, 0.05])
    assert runs[0].config().robot["name"] == "paper-arm"
    assert runs[1].config().robot["name"] == "planar-3dof"
    # one more value leaves the other runs' ids alone; a change of the base changes them all
    more = parse_study(text.replace("[0.1, 1, 10]", "[0.1, 1, 10, 100]")).runs()
    assert {r.run_id for r in runs} < {r.run_id for r in more}
    other = parse_study(text.replace('base = "paper"', 'base = "paper"\n[overrides]\n'
                                     '"control.torque_limit" = 3.0')).runs()
    assert not {r.run_id for r in runs} & {r.run_id for r in other}


def test_gamma_scale_multiplies_the_default_gamma_when_the_base_has_none():
    from conftest import robot

    from ocr.control.defaults import default_optimal_gains

    study = parse_study('[base.robot]\nname = "planar-3dof"\n[grid]\n'
                        '"optimal.gamma_scale" = [1, 10]\ncontroller = ["pid+oc", "pid"]\n')
    runs = study.runs()
    default = default_optimal_gains(robot("planar-3dof")).gamma
    assert runs[0].config().controllers[0]["gamma"] == pytest.approx(default)
    assert runs[2].config().controllers[0]["gamma"] == pytest.approx(10 * default)
    assert "gamma" not in runs[1].config().controllers[0]  # pid: no optimiser, no gamma
    with pytest.raises(ConfigError, match="set the gains themselves here instead"):
        parse_study('base = "paper"\n[overrides]\n"optimal.gamma_scale" = 2\n')


def test_monte_carlo_draws_are_reproducible_and_independent_of_the_count():
    text = """
base = "paper"
[grid]
controller = ["pid"]
[monte_carlo]
samples = {n}
seed = 7
"plant.mismatch.seed" = "sample-index"
"trajectory.amplitude" = {{uniform = [0.05, 0.1]}}
"""
    three = parse_study(text.format(n=3)).runs()
    five = parse_study(text.format(n=5)).runs()
    assert [r.params for r in three] == [r.params for r in five[:3]]
    assert [r.params["plant.mismatch.seed"] for r in five] == [0, 1, 2, 3, 4]
    amplitudes = [r.params["trajectory.amplitude"] for r in five]
    assert len(set(amplitudes)) == 5 and all(0.05 <= a <= 0.1 for a in amplitudes)
    assert three[1].config().trajectory["amplitude"] == amplitudes[1]
    reseeded = parse_study(text.format(n=3).replace("seed = 7", "seed = 8")).runs()
    assert [r.params["trajectory.amplitude"] for r in reseeded] != amplitudes[:3]


@pytest.mark.parametrize("text, match", [
    ('base = "paper"\n[gird]\ncontroller = ["pid"]', "did you mean 'grid'"),
    ('base = "paper"\n[grid]\n"robt.name" = ["paper-arm"]', "did you mean 'robot'"),
    ('base = "paper"\n[grid]\n"optimal.gama" = [0.1]', "did you mean 'gamma'"),
    ('base = "paper"\n[grid]\n"plant.mismatch.sed" = [1]', "did you mean 'seed'"),
    ('base = "paper"\n[grid]\ncontroler = ["pid"]', "did you mean 'controller'"),
    ('base = "paper"\n[grid]\ncontroller = ["osd"]', "did you mean 'osc'"),
    ('base = "paper"\n[grid]\ncontroller = ["pid", "pid"]', "appears twice"),
    ('base = "paper"\n[monte_carlo]\nsamples = 2\n"plant.mismatch.seed" = {unifrom = [0, 1]}',
     "did you mean 'uniform'"),
    ('base = "papr"', "no bundled experiment 'papr'"),
    ('[grid]\ncontroller = ["pid"]', "needs a base experiment"),
])
def test_bad_keys_are_refused_in_one_line_with_a_suggestion(text, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_study(text, source="bad.toml").runs()
    assert "\n" not in str(info.value)


def test_unknown_trajectory_key_fails_before_any_run(tmp_path):
    study = parse_study('base = "paper"\n[grid]\n"trajectory.amplitud" = [0.05]\n')
    with pytest.raises(TrajectoryError, match="did you mean 'amplitude'"):
        run_study(study, tmp_path, progress=False)
    assert read_results(tmp_path) == []


def test_toml_writer_round_trips():
    data = {"a": {"b": 1, "c": [1.5, -2e-7, float("inf")], "d": {"e": "x\"y", "f": True}},
            "controllers": [{"name": "pid+oc", "gamma": [0.3, 0.5]}, {"type": "osc"}],
            "t": {"center": [0.1, 0.0], "odd key": {"in": [[1, 2]]}}}
    assert tomllib.loads(dumps_toml(data)) == data


def test_rows_have_params_and_metrics(reference, tiny):
    rows = reference.rows
    assert len(rows) == 4 and reference.executed == 4
    with open(reference.csv_path, newline="") as f:
        header = next(csv.reader(f))
    assert header == result_columns(tiny)
    assert [r["plant.mismatch.seed"] for r in rows] == ["0", "1", "0", "1"]
    assert [r["controller"] for r in rows] == ["pid", "pid", "pid+oc", "pid+oc"]
    for r in rows:
        assert r["status"] == "completed" and r["robot"] == "paper-arm"
        assert float(r["rms_error"]) ** 2 == pytest.approx(float(r["rms_x"]) ** 2
                                                           + float(r["rms_z"]) ** 2)
        assert r["rms_y"] == "" and int(r["samples"]) == 251 and r["redundancy"] == "0"
        assert 0 < float(r["tau_rms_max"]) <= 3.5 and float(r["torque_peak"]) <= 3.5 + 1e-9
    # different plants: the seeds give different errors
    assert rows[0]["rms_error"] != rows[1]["rms_error"]
    assert (reference.out_dir / "study.toml").read_text() == TINY
    # each run's experiment, as `ocr run` reads it
    config = load_config(reference.out_dir / "runs" / f"{rows[3]['run_id']}.toml")
    assert config.name == f"tiny-{rows[3]['run_id']}" and config.plant["mismatch"]["seed"] == 1
    assert [c["name"] for c in config.controllers] == ["pid+oc"]


def test_resume_skips_done_runs_and_redoes_a_deleted_one(tiny, tmp_path, monkeypatch):
    first = run_study(tiny, tmp_path, progress=False)
    assert (first.executed, first.skipped) == (4, 0)
    calls = []
    real = runner.execute_run

    def counting(run):
        calls.append(run.run_id)
        return real(run)

    monkeypatch.setattr(runner, "execute_run", counting)
    again = run_study(tiny, tmp_path, progress=False)
    assert calls == [] and (again.executed, again.skipped) == (0, 4)
    assert deterministic(again.rows) == deterministic(first.rows)

    path = tmp_path / "results.csv"
    lines = path.read_text().splitlines(keepends=True)
    removed = lines.pop(2)  # the second run
    path.write_text("".join(lines))
    third = run_study(tiny, tmp_path, progress=False)
    assert calls == [removed.split(",")[0]] and third.executed == 1
    assert deterministic(third.rows) == deterministic(first.rows)
    assert len(read_results(tmp_path)) == 4


def test_a_half_written_last_line_is_dropped_and_redone(tiny, tmp_path):
    first = run_study(tiny, tmp_path, progress=False)
    path = tmp_path / "results.csv"
    text = path.read_text()
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    path.write_text(text[:len(text) - len(last) // 2 - 1])  # crash in the middle of the row
    assert len(read_results(path)) == 3
    again = run_study(tiny, tmp_path, progress=False)
    assert again.executed == 1 and again.rows[-1]["run_id"] == last.split(",")[0]
    assert deterministic(again.rows) == deterministic(first.rows)
    assert path.read_text().count("\n") == 5


def test_csv_of_another_study_is_refused(tiny, tmp_path):
    (tmp_path / "results.csv").write_text("run_id,index,other\n")
    (tmp_path / "study.toml").write_text("# the other study's file\n")
    with pytest.raises(ResultsError, match="another study"):
        run_study(tiny, tmp_path, progress=False)
    # Nothing of the other study was touched.
    assert (tmp_path / "study.toml").read_text() == "# the other study's file\n"
    assert (tmp_path / "results.csv").read_text() == "run_id,index,other\n"
    assert not (tmp_path / "runs").exists()


def test_diverged_runs_are_rows(tmp_path):
    text = """
base = "paper"
[overrides]
"experiment.duration" = 0.3
"optimal.clamp_tau_o" = false
[grid]
controller = ["pid+oc"]
"optimal.gamma_scale" = [1, 1000]
"""
    rows = run_study(parse_study(text), tmp_path, progress=False).rows
    assert [r["status"] for r in rows] == ["completed", "diverged"]
    assert "ran away" in rows[1]["message"] and float(rows[1]["run_time"]) > 0
    # the metrics cover the samples before the divergence
    assert int(rows[1]["samples"]) < int(rows[0]["samples"]) == 301
    assert float(rows[1]["rms_error"]) > 0


def test_local_processes_give_the_same_rows(reference, tiny, tmp_path):
    result = run_study(tiny, tmp_path, workers=2, progress=False)
    assert result.executed == 4
    assert deterministic(result.rows) == deterministic(reference.rows)


@pytest.mark.slow
def test_dask_cluster_gives_the_same_rows(reference, tiny, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        result = run_study(tiny, tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert result.executed == 4
    assert deterministic(result.rows) == deterministic(reference.rows)


def test_executor_errors():
    with pytest.raises(ExecutorError, match="--workers"):
        make_executor(workers=0)
    with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=1.0)


def test_bundled_studies_expand():
    names = bundled_studies()
    assert {"paper-vs-redundant", "panda-circle", "gamma-sweep", "mass-mismatch"} <= set(names)
    for name in names:
        study = resolve_study(name)
        runs = study.runs()
        assert study.name == name and runs and names[name]
        assert len({r.run_id for r in runs}) == len(runs)
    with pytest.raises(ConfigError, match="did you mean 'gamma-sweep'"):
        resolve_study("gama-sweep")


def test_cli_sweep_end_to_end(tmp_path, capsys):
    study = tmp_path / "mine.toml"
    study.write_text('name = "mine"\nbase = "paper"\n[grid]\ncontroller = ["pid", "osc"]\n')
    out = tmp_path / "out"
    args = ["sweep", str(study), "--out", str(out), "--duration", "0.2", "--quiet"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "2 runs (0 already done, 2 executed)" in text and str(out / "results.csv") in text
    assert "pid" in text and "osc" in text and "completed" in text
    assert [r["controller"] for r in read_results(out)] == ["pid", "osc"]
    assert main(args + ["--limit", "1"]) == 0
    assert "1 runs (1 already done, 0 executed)" in capsys.readouterr().out
    assert main(["sweep", "--list"]) == 0
    assert "gamma-sweep" in capsys.readouterr().out
    assert main(["sweep", "no-such-study"]) == 2
    assert "unknown study" in capsys.readouterr().err


def test_a_sweep_stopped_while_writing_the_study_copy_leaves_a_folder_the_next_one_takes(
        tiny, tmp_path, monkeypatch):
    """The study record is written before the copy; a sweep killed while it wrote the copy in
    place left it truncated, and every later sweep refused the folder ("not written by ocr":
    the killed-sweep test of tests/test_faults.py, seen under load). Stopped at the same point
    (the copy's text half written), the folder keeps no partial copy and resumes."""
    import io
    import os

    real = os.fdopen

    class Stopped(Exception):
        pass

    class HalfThenStop(io.TextIOWrapper):
        def write(self, text):
            if text == tiny.text:
                super().write(text[: len(text) // 2])
                self.flush()
                raise Stopped
            return super().write(text)

    def fdopen(fd, mode="r", *args, **kwargs):
        if "w" in mode:
            return HalfThenStop(real(fd, mode.replace("w", "wb"), buffering=0),
                                encoding=kwargs.get("encoding", "utf-8"))
        return real(fd, mode, *args, **kwargs)

    monkeypatch.setattr(os, "fdopen", fdopen)
    with pytest.raises(Stopped):
        run_study(tiny, tmp_path, progress=False)
    monkeypatch.undo()
    assert not (tmp_path / "study.toml").exists()
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    done = run_study(tiny, tmp_path, progress=False)
    assert done.executed == 4
    assert (tmp_path / "study.toml").read_text(encoding="utf-8") == tiny.text
