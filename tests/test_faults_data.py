"""Nothing of the user's is deleted or written through (issue 19, items 1-6 and 15): real files,
links and processes; the code under test runs in a fresh ``python -m ocr.cli`` each time."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_faults import ENV, csv_rows, ocr, one_error_line, study_file

QUICK = ("--controller", "pid", "--duration", "0.05", "--no-plots", "--quiet")


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.is_symlink()}


# -- 1. the clean-up of staging folders removes only ocr's own ----------------------------------

def test_a_run_keeps_the_users_dot_ocr_folders_and_removes_only_marked_leftovers(tmp_path):
    old = time.time() - 3600
    users = [tmp_path / ".ocr-cache", tmp_path / ".ocr-99999999-mine"]
    for folder in users:
        folder.mkdir()
        (folder / "data").write_text("the user's")
        os.utime(folder, (old, old))
    # A leftover of ocr's own: a process that made its staging folder and died.
    made = subprocess.run([sys.executable, "-c", "import os; from ocr.lifecycle import "
                           f"make_scratch; print(make_scratch({str(tmp_path)!r})); os._exit(0)"],
                          env=ENV, capture_output=True, text=True, check=True)
    leftover = Path(made.stdout.strip())
    assert leftover.is_dir() and (leftover / ".ocr-scratch.json").is_file()
    proc = ocr("run", "paper-arm", *QUICK, "--out", str(tmp_path / "res"))
    assert proc.returncode == 0, proc.stderr
    assert not leftover.exists()
    for folder in users:
        assert (folder / "data").read_text() == "the user's"


def test_a_forged_marker_naming_another_pid_is_not_enough(tmp_path):
    forged = tmp_path / ".ocr-99999998-x"
    forged.mkdir()
    (forged / ".ocr-scratch.json").write_text('{"ocr_scratch": 1, "pid": 12}')
    (forged / "data").write_text("kept")
    assert ocr("run", "paper-arm", *QUICK, "--out", str(tmp_path / "res")).returncode == 0
    assert (forged / "data").read_text() == "kept"


def test_a_marked_leftover_killed_before_its_rename_is_removed_an_empty_one_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    marked, empty = tmp_path / f".ocr~{dead}-abc", tmp_path / f".ocr~{dead}-def"
    for folder in (marked, empty):
        folder.mkdir()
    (marked / ".ocr-scratch.json").write_text(json.dumps({"ocr_scratch": 1, "pid": int(dead)}))
    assert ocr("run", "paper-arm", *QUICK, "--out", str(tmp_path / "res")).returncode == 0
    assert not marked.exists() and empty.is_dir()


# -- 2. links planted in a study folder are not followed ----------------------------------------

@pytest.mark.slow
def test_links_planted_in_a_study_folder_are_not_followed(tmp_path):
    study = study_file(tmp_path, "st", "", '"experiment.duration" = 0.05')
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "st"
    out.mkdir()
    for name, target in ((".ocr.lock", victim), ("results.csv", victim),
                         (".ocr.study.json", victim), ("runs", elsewhere)):
        (out / name).symlink_to(target)
        proc = ocr("sweep", str(study), "--out", str(out), "--quiet")
        one_error_line(proc, "symbolic link", name)
        (out / name).unlink()
        assert victim.read_text() == "precious\n" and list(elsewhere.iterdir()) == []
    proc = ocr("sweep", str(study), "--out", str(out), "--quiet")  # without the links: fine
    assert proc.returncode == 0, proc.stderr
    assert [r["status"] for r in csv_rows(out)] == ["completed"]


# -- 3. --overwrite replaces only what ocr's manifest lists -------------------------------------

def test_overwrite_refuses_a_folder_with_an_empty_manifest_and_foreign_files(tmp_path):
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "summary.json").write_text('{"format":1,"files":{}}')
    (fake / "thesis.tex").write_text("\\chapter{Two years}")
    proc = ocr("run", "paper-arm", *QUICK, "--out", str(fake), "--overwrite")
    one_error_line(proc, "thesis.tex", "did not write")
    assert (fake / "thesis.tex").read_text() == "\\chapter{Two years}"


def test_overwrite_keeps_the_users_files_in_a_real_results_folder(tmp_path):
    res = tmp_path / "res"
    assert ocr("run", "paper-arm", *QUICK, "--out", str(res)).returncode == 0
    (res / "analysis").mkdir()
    (res / "analysis" / "fit.ipynb").write_text("{}")
    (res / "notes.md").write_text("mine")
    before = _tree(res)
    proc = ocr("run", "paper-arm", *QUICK, "--out", str(res), "--overwrite")
    one_error_line(proc, "analysis/", "notes.md", "move them out")
    assert _tree(res) == before
    (res / "notes.md").unlink()
    (res / "analysis" / "fit.ipynb").unlink()
    (res / "analysis").rmdir()
    proc = ocr("run", "paper-arm", *QUICK, "--out", str(res), "--overwrite")
    assert proc.returncode == 0, proc.stderr  # only ocr's files: replaced


# -- 4. a results.csv ocr did not write is never truncated ---------------------------------------

def test_a_results_csv_without_a_newline_is_refused_not_emptied(tmp_path):
    study = study_file(tmp_path, "st", "", '"experiment.duration" = 0.05')
    out = tmp_path / "st"
    out.mkdir()
    (out / "results.csv").write_bytes(b"my,data")
    proc = ocr("sweep", str(study), "--out", str(out), "--quiet")
    one_error_line(proc, "results.csv", "does not truncate")
    assert (out / "results.csv").read_bytes() == b"my,data"


# -- 5 and 15. names from files stay one folder name, checked before the run --------------------

def test_a_study_name_that_is_a_path_is_refused(tmp_path):
    target = tmp_path / "abs"
    study = tmp_path / "s.toml"
    study.write_text(f'name = "{target}"\nbase = "paper"\n[grid]\ncontroller = ["pid"]\n')
    one_error_line(ocr("sweep", str(study), "--quiet", cwd=tmp_path), "name", "folder name")
    assert not target.exists() and not (tmp_path / "results").exists()


def test_experiment_names_with_dot_dot_or_nul_fail_before_the_simulation(tmp_path):
    for name in ("../../x", "a\\u0000b"):
        config = tmp_path / "e.toml"
        config.write_text(f'[experiment]\nname = "{name}"\nduration = 1000.0\n'
                          '[robot]\nname = "paper-arm"\n')
        start = time.monotonic()
        proc = ocr("run", str(config), "--no-plots", "--quiet", cwd=tmp_path)
        one_error_line(proc, "experiment.name", "folder name")
        assert time.monotonic() - start < 30  # a 1000 s simulation was not run first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.toml"]
    assert not (tmp_path.parent / "x").exists()


# -- 6. --html never overwrites the results ------------------------------------------------------

@pytest.mark.slow
def test_html_inside_the_results_folder_is_refused(tmp_path):
    res = tmp_path / "res"
    proc = ocr("run", "paper-arm", *QUICK, "--out", str(res), "--html", str(res / "summary.json"))
    one_error_line(proc, "inside the results folder")
    assert not res.exists()
    assert ocr("run", "paper-arm", *QUICK, "--out", str(res)).returncode == 0
    summary = (res / "summary.json").read_bytes()
    for args in (("run", "paper-arm", *QUICK, "--out", str(res), "--overwrite"),
                 ("replay", str(res), "--overwrite")):
        proc = ocr(*args, "--html", str(res / "summary.json"))
        one_error_line(proc, "inside the results folder")
    assert (res / "summary.json").read_bytes() == summary
    assert json.loads(summary)["format"] == 1
