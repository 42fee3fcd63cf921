"""Every input bounded (issue 19, items 7-12): huge meshes, absurd speeds and grids, FIFOs, bad
scheduler addresses and huge values fail fast in one line; real files and processes."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from test_faults import PAPER_URDF, ocr, one_error_line, run_folder, spawn, study_file

assert run_folder  # the module-scoped results folder of test_faults (a fixture)

QUICK = ("--controller", "pid", "--duration", "0.05", "--no-plots", "--quiet")


def _mesh_urdf(folder: Path, visuals: int, mesh_bytes: int) -> Path:
    """paper-arm with ``visuals`` visuals of link1 drawing one STL of ``mesh_bytes`` bytes."""
    mesh = folder / "big.stl"
    with mesh.open("wb") as f:  # a binary STL header and no triangles: valid, and sparse
        f.write(b"\0" * 84)
        f.truncate(mesh_bytes)
    visual = '<visual><geometry><mesh filename="big.stl"/></geometry></visual>'
    text = PAPER_URDF.read_text(encoding="utf-8")
    urdf = folder / "arm.urdf"
    urdf.write_text(text.replace('<link name="link1">', '<link name="link1">' + visual * visuals,
                                 1), encoding="utf-8")
    return urdf


# -- 7. a recording's meshes are bounded ---------------------------------------------------------

@pytest.mark.parametrize(("visuals", "mesh_mb", "why"), [(200, 1, "more than 128 MB"),
                                                           (1, 40, "larger than 32 MB")])
def test_a_recording_with_too_much_mesh_data_draws_a_stick_figure_fast(tmp_path, visuals,
                                                                       mesh_mb, why):
    urdf = _mesh_urdf(tmp_path, visuals, mesh_mb << 20)
    start = time.monotonic()
    proc = ocr("run", str(urdf), *QUICK, "--out", str(tmp_path / "res"),
               "--html", str(tmp_path / "rec.html"), timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - start < 30
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("ocr: warning:")]
    assert any(why in w and "stick figure" in w for w in warnings), proc.stderr
    assert (tmp_path / "rec.html").stat().st_size < 20 << 20


# -- 8. --speed is bounded by the frame count, before anything is allocated ---------------------


@pytest.mark.parametrize("speed", ["1e-9", "1e-5"])
def test_a_tiny_replay_speed_is_one_line_naming_the_slowest_allowed(run_folder, tmp_path, speed):
    proc = ocr("replay", str(run_folder), "--html", str(tmp_path / "x.html"), "--speed", speed,
               timeout=60)
    one_error_line(proc, "frames", "give --speed")
    assert not (tmp_path / "x.html").exists()


# -- 9. a study's size is checked before its runs are built --------------------------------------

@pytest.mark.slow
def test_a_huge_grid_or_sample_count_is_refused_before_any_run_is_built(tmp_path):
    values = ", ".join(f"{0.1 + i * 1e-4:.4f}" for i in range(1000))
    steps = ", ".join(f"{1e-3 + i * 1e-7:.7f}" for i in range(1000))
    grid = study_file(tmp_path, "grid", f'"experiment.duration" = [{values}]\n'
                      f'"control.sample_time" = [{steps}]')
    mc = tmp_path / "mc.toml"
    mc.write_text('name = "mc"\nbase = "paper"\n[overrides]\n"experiment.duration" = 0.05\n'
                  '[grid]\ncontroller = ["pid"]\n[monte_carlo]\nsamples = 1000000000\n'
                  '"control.sample_time" = {uniform = [0.001, 0.002]}\n', encoding="utf-8")
    for study in (grid, mc):
        start = time.monotonic()
        proc = ocr("sweep", str(study), "--limit", "1", "--out", str(tmp_path / "o"), "--quiet")
        one_error_line(proc, "runs, more than the 10000 allowed", "--max-runs")
        assert time.monotonic() - start < 20 and not (tmp_path / "o").exists()
    # --limit builds only the runs it keeps, however many the study has
    proc = ocr("sweep", str(mc), "--limit", "2", "--max-runs", "2000000000", "--out",
               str(tmp_path / "o"), "--quiet", timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "2 runs" in proc.stdout


# -- 10. a FIFO is refused before it is opened ---------------------------------------------------

@pytest.mark.slow
def test_a_fifo_urdf_config_or_study_is_refused_without_blocking(tmp_path):
    for name, argv in (("arm.urdf", ("run",)), ("exp.toml", ("run",)), ("st.toml", ("sweep",))):
        fifo = tmp_path / name
        os.mkfifo(fifo)
        proc = ocr(*argv, str(fifo), "--out", str(tmp_path / "o"), "--quiet", timeout=30)
        one_error_line(proc, str(fifo), "not a regular file")


@pytest.mark.slow
def test_fifos_planted_in_a_study_folder_do_not_block_a_sweep(tmp_path):
    study = study_file(tmp_path, "st", "", '"experiment.duration" = 0.05')
    out = tmp_path / "st"
    out.mkdir()
    for name in ("study.toml", "results.csv", ".ocr.study.json", ".ocr.lock"):
        (out / name).unlink(missing_ok=True)  # an earlier sweep made the lock file
        os.mkfifo(out / name)
        proc = ocr("sweep", str(study), "--out", str(out), "--quiet", timeout=30)
        one_error_line(proc, name, "not a regular file")
        (out / name).unlink()
    os.mkfifo(out / "summary.json")  # not read as an `ocr run` folder's summary: no hang
    assert ocr("sweep", str(study), "--out", str(out), "--quiet", timeout=30).returncode == 0


def test_a_replay_whose_metadata_names_a_fifo_is_refused(tmp_path):
    import json

    import numpy as np

    res = tmp_path / "res"
    assert ocr("run", "paper-arm", *QUICK, "--out", str(res)).returncode == 0
    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)
    npz = res / "pid.npz"
    with np.load(npz, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"][()]))
    meta["robot"] = {"path": str(fifo), "frame": "tip", "axes": "xz"}
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(npz, **arrays)
    proc = ocr("replay", str(res), "--html", str(tmp_path / "x.html"), timeout=30)
    one_error_line(proc, "not a regular file")


# -- 11. a malformed scheduler address fails at once, quietly -----------------------------------

def test_a_garbage_scheduler_address_is_one_line_and_no_hang(tmp_path):
    study = study_file(tmp_path, "st", "", '"experiment.duration" = 0.05')
    proc = spawn("sweep", str(study), "--scheduler", "garbage", "--out", str(tmp_path / "o"))
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 2, err
    assert err.strip().splitlines() == [err.strip()] and "HOST:PORT" in err, err
    assert not (tmp_path / "o").exists()


# -- 12. long values are shortened in messages ---------------------------------------------------

def test_a_huge_q0_gives_a_short_message(tmp_path):
    config = tmp_path / "big.toml"
    config.write_text('[robot]\nname = "paper-arm"\nq0 = [' + ", ".join(["0.1"] * 200_000)
                      + "]\n", encoding="utf-8")
    line = one_error_line(ocr("run", str(config), "--out", str(tmp_path / "o"), "--quiet"),
                          "q0 needs 2", "200000 items")
    assert len(line) < 400
    line = one_error_line(ocr("run", "paper-arm", "--q0", ",".join(["1"] * 50_000), "--out",
                              str(tmp_path / "o"), "--quiet"), "--q0", "needs 2")
    assert len(line) < 400
