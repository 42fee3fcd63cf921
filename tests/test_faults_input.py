"""Tampered and hostile input is one line, never a traceback (issue 19, items 13-18): real
results folders edited on disk, real FIFOs, a real full disk (a small tmpfs), real permissions."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_faults import ENV, csv_rows, ocr, one_error_line, run_folder, study_file

assert run_folder  # the module-scoped results folder of test_faults (a fixture)

QUICK = ("--controller", "pid", "--duration", "0.05", "--no-plots", "--quiet")



def _arrays(npz: Path) -> dict[str, np.ndarray]:
    with np.load(npz, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _edit_series(folder: Path, **changes) -> None:
    arrays = _arrays(folder / "pid.npz")
    arrays.update(changes)
    np.savez(folder / "pid.npz", **arrays)


def _huge_header(folder: Path) -> None:
    """Replace t.npy by a header declaring 10^11 x 2 floats and 16 bytes of data."""
    from numpy.lib import format as npformat

    src, dst = folder / "pid.npz", folder / "new.npz"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename == "t.npy":
                import io

                buf = io.BytesIO()
                npformat.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (10**11, 2)})
                zout.writestr("t.npy", buf.getvalue() + b"\0" * 16)
            else:
                zout.writestr(info, zin.read(info))
    dst.replace(src)


def _edit_summary(folder: Path, npz: str) -> None:
    summary = json.loads((folder / "summary.json").read_text())
    summary["files"]["pid"]["npz"] = npz
    (folder / "summary.json").write_text(json.dumps(summary))


def _summary_link(folder: Path) -> None:
    (folder / "summary.json").rename(folder.parent / "elsewhere.json")
    (folder / "summary.json").symlink_to(folder.parent / "elsewhere.json")


_DEEP = "[" * 100_000 + "]" * 100_000
_TAMPER = {
    "nan-t": lambda f: _edit_series(f, t=np.full(len(_arrays(f / "pid.npz")["t"]), np.nan)),
    "nan-q": lambda f: _edit_series(f, q=np.full_like(_arrays(f / "pid.npz")["q"], np.nan)),
    "reversed-t": lambda f: _edit_series(f, t=_arrays(f / "pid.npz")["t"][::-1].copy()),
    "2d-t": lambda f: _edit_series(f, t=np.stack([_arrays(f / "pid.npz")["t"]] * 2, axis=1)),
    "meta-list": lambda f: _edit_series(f, meta=np.array("[1, 2]")),
    "meta-deep": lambda f: _edit_series(f, meta=np.array(_DEEP)),
    "summary-deep": lambda f: (f / "summary.json").write_text(_DEEP),
    "huge-header": _huge_header,
    "npz-dotdot": lambda f: _edit_summary(f, "../x.npz"),
    "npz-absolute": lambda f: _edit_summary(f, str(f / "pid.npz")),
    "summary-link": _summary_link,
}


# -- 13. a tampered results folder is one line in ocr replay -------------------------------------

@pytest.mark.parametrize("case", sorted(_TAMPER))
def test_a_tampered_results_folder_is_one_line_in_replay(run_folder, tmp_path, case):
    folder = tmp_path / "res"
    shutil.copytree(run_folder, folder)
    if case == "npz-dotdot":
        shutil.copy(run_folder / "pid.npz", tmp_path / "x.npz")  # it exists: still not read
    _TAMPER[case](folder)
    proc = ocr("replay", str(folder), "--html", str(tmp_path / "x.html"), timeout=60)
    line = one_error_line(proc)
    assert len(line) < 600
    assert not (tmp_path / "x.html").exists()


# -- 14. deep nesting in TOML is one line -------------------------------------------------------

def test_deeply_nested_toml_is_one_line(tmp_path):
    deep = "x = " + "[" * 50_000 + "]" * 50_000 + "\n"
    config = tmp_path / "deep.toml"
    config.write_text('[robot]\nname = "paper-arm"\n[experiment]\n' + deep, encoding="utf-8")
    one_error_line(ocr("run", str(config), "--quiet", "--out", str(tmp_path / "o")),
                   "nested too deeply")
    study = tmp_path / "deepstudy.toml"
    study.write_text('name = "d"\nbase = "paper"\n' + deep, encoding="utf-8")
    one_error_line(ocr("sweep", str(study), "--quiet", "--out", str(tmp_path / "o")),
                   "nested too deeply")


# -- 16. a sweep on a full disk is one line, the rows kept ---------------------------------------

def _tmpfs(folder: Path, options: str):
    """A small tmpfs mounted at ``folder`` (the suite runs as root, as .ci/run does)."""
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.fail(f"this case needs root to mount a small tmpfs: {done.stderr.strip()}")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KB tmpfs, unmounted afterwards."""
    yield from _tmpfs(tmp_path / "disk", "size=256k")


@pytest.fixture
def read_only_mount(tmp_path):
    """A read-only tmpfs (read-only even for root), unmounted afterwards."""
    yield from _tmpfs(tmp_path / "ro", "ro,size=64k")


def test_a_sweep_on_a_full_disk_is_one_line_and_keeps_the_rows(tmp_path, small_disk):
    study = study_file(tmp_path, "st", '"control.sample_time" = [0.001, 0.002]',
                       '"experiment.duration" = 0.05')
    out = small_disk / "st"
    proc = ocr("sweep", str(study), "--out", str(out), "--limit", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    with open(small_disk / "filler", "wb", buffering=0) as f:  # fill it to the last block
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError:
            pass
    proc = ocr("sweep", str(study), "--out", str(out), "--quiet")
    one_error_line(proc, "No space left on device", "resume")
    assert [r["status"] for r in csv_rows(out)] == ["completed"]


# -- 17. replay --html into a read-only folder is one line ---------------------------------------

def test_replay_html_into_a_read_only_folder_is_one_line(run_folder, open_tmp, unprivileged):
    import os

    folder = open_tmp / "res"
    shutil.copytree(run_folder, folder)
    for path in (folder, *folder.iterdir()):
        os.chmod(path, 0o755 if path.is_dir() else 0o644)
    read_only = open_tmp / "ro"
    read_only.mkdir()
    os.chmod(read_only, 0o555)
    done = subprocess.run([sys.executable, "-m", "ocr.cli", "replay", str(folder), "--html",
                           str(read_only / "x.html")], cwd=open_tmp, capture_output=True,
                          text=True, timeout=60, preexec_fn=unprivileged,
                          env={**ENV, "HOME": str(open_tmp), "MPLCONFIGDIR": str(open_tmp)})
    one_error_line(done, "cannot write")


def test_write_html_into_a_read_only_mount_raises_one_results_error(run_folder,
                                                                     read_only_mount):
    from ocr.exceptions import ResultsError
    from ocr.experiments.results import read_results, robot_ref_of
    from ocr.viz.recording import write_html

    result = read_results(run_folder)["pid"]
    with pytest.raises(ResultsError, match="cannot write .*Read-only file system"):
        write_html(robot_ref_of(result.meta).load(), result, read_only_mount / "x.html")


# -- 18. any Unicode round-trips through the TOML ocr writes -------------------------------------

def test_toml_written_by_ocr_reads_back_equal_for_any_unicode():
    import tomllib

    from ocr.experiments.toml_writer import dumps_toml

    texts = ["arm 😀", "𝔘𝔫𝔦𝔠𝔬𝔡𝔢", 'quote " and \\ backslash', "tab\tnew\nline\rcr",
             "nul\0 del\x7f bell\x07 esc\x1b", "é ü ß 中文 ﷽", "\U0010fffd"]
    data = {"experiment": {"name": texts[0], "description": texts},
            "robot": {"name": "paper-arm"}, "keys": {t: i for i, t in enumerate(texts)},
            "controllers": [{"name": t} for t in texts]}
    assert tomllib.loads(dumps_toml(data)) == data


def test_an_emoji_name_runs_and_reruns_from_its_config_and_as_a_study(tmp_path):
    config = tmp_path / "e.toml"
    config.write_text('[experiment]\nname = "arm 😀"\nduration = 0.05\n[robot]\n'
                      'name = "paper-arm"\n[[controllers]]\ntype = "pid"\n', encoding="utf-8")
    proc = ocr("run", str(config), "--no-plots", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    saved = tmp_path / "results" / "arm 😀" / "config.toml"
    proc = ocr("run", str(saved), "--no-plots", "--quiet", "--out", str(tmp_path / "again"))
    assert proc.returncode == 0, proc.stderr
    study = tmp_path / "s.toml"
    study.write_text('name = "study 🚀"\nbase = "paper"\n[overrides]\n'
                     '"experiment.duration" = 0.05\n"experiment.description" = "ü 🧪"\n'
                     '[grid]\ncontroller = ["pid"]\n', encoding="utf-8")
    proc = ocr("sweep", str(study), "--quiet", "--out", str(tmp_path / "st"))
    assert proc.returncode == 0, proc.stderr
    assert [r["status"] for r in csv_rows(tmp_path / "st")] == ["completed"]
