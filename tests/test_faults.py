"""Faults, as a user or a hostile input would cause them (issue 10): real processes, real signals,
psutil for leftovers; nothing of the code under test is mocked."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p), "PYTHONUNBUFFERED": "1"}
PAPER_URDF = REPO / "robots" / "paper_arm.urdf"


def ocr(*args: str, cwd: Path | None = None, timeout: float = 120,
        env: dict | None = None) -> subprocess.CompletedProcess:
    """``python -m ocr.cli ARGS`` in a fresh process (the checkout under test first on the path)."""
    return subprocess.run([sys.executable, "-m", "ocr.cli", *args], cwd=cwd, env=env or ENV,
                          capture_output=True, text=True, timeout=timeout)


def spawn(*args: str, cwd: Path | None = None, **kwargs) -> subprocess.Popen:
    """Start ``python -m ocr.cli ARGS`` without waiting (stdout/stderr to pipes)."""
    return subprocess.Popen([sys.executable, "-m", "ocr.cli", *args], cwd=cwd, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def one_error_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Exit 2 and a single ``ocr: error:`` line (no traceback) containing every needle."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("ocr: error: "), proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def study_file(folder: Path, name: str, grid: str, overrides: str = "") -> Path:
    """A tiny study on paper-arm (pid only, short runs)."""
    path = folder / f"{name}.toml"
    path.write_text(f'name = "{name}"\nbase = "paper"\n[overrides]\n{overrides}\n'
                    f'[grid]\ncontroller = ["pid"]\n{grid}\n', encoding="utf-8")
    return path


def csv_rows(folder: Path) -> list[dict[str, str]]:
    import csv

    with (folder / "results.csv").open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


def wait_gone(pids: list[int], timeout: float) -> list[int]:
    """The pids still alive (not zombies) after up to ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        alive = [p for p in alive if _alive(p)]
        if alive:
            time.sleep(0.1)
    return alive


def _alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def kill_all(pids: list[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# -- 1. one bad run never blocks a study -------------------------------------------------------

@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_run_that_runs_out_of_memory_is_an_error_row_and_the_others_run(tmp_path, workers):
    study = study_file(tmp_path, "bad", '"experiment.duration" = [0.2, 1e9, 0.3]')
    out = tmp_path / "out"
    for attempt in range(2):  # the second call resumes: nothing left to do, same rows
        proc = ocr("sweep", str(study), "--out", str(out), "--quiet", "--workers", workers)
        assert proc.returncode == 1, proc.stderr
        assert "Traceback" not in proc.stderr
        rows = {float(r["experiment.duration"]): r for r in csv_rows(out)}
        assert len(rows) == 3
        assert rows[0.2]["status"] == rows[0.3]["status"] == "completed"
        assert rows[1e9]["status"] == "error" and "MemoryError" in rows[1e9]["message"]
        assert f"{3 * attempt} already done" in proc.stdout
