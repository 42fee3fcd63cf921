"""Limits before work: absurd sizes are refused in one line before anything is allocated, output
locations are checked before the simulation, and numerical trouble is one divergence message,
not a stream of numpy warnings. Real processes; read-only folders as an unprivileged user."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO

from ocr.exceptions import ConfigError
from ocr.sim.budget import MAX_SAMPLES, check_budget


def ocr(*argv: str, cwd: Path, demote=None, timeout: float = 120.0):
    """Run ``python -m ocr.cli ARGV`` in a real process (demoted by ``demote`` if given)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "HOME": str(cwd), "MPLCONFIGDIR": str(cwd)}
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "ocr.cli", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=demote)
    return done, time.monotonic() - start


def one_line_error(done) -> str:
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ocr: error: "), done.stderr
    return lines[0]


@pytest.mark.parametrize(("argv", "word"), [
    (["--duration", "1e9"], "beyond the cap"),
    (["--sample-time", "1e-15"], "beyond the cap"),
    (["--duration", "1e6"], "--max-samples"),
    (["--sample-time", "100", "--duration", "20"], "longer than the run"),
])
def test_absurd_runs_are_refused_at_once(argv, word, tmp_path):
    done, seconds = ocr("run", "paper-arm", *argv, "--out", str(tmp_path / "o"), "--quiet",
                        cwd=tmp_path)
    assert word in one_line_error(done)
    assert seconds < 30 and not (tmp_path / "o").exists()


@pytest.mark.parametrize(("line", "word"), [
    ("substeps = 100000000", "substeps"),
    ("substeps = 0", "substeps"),
])
def test_absurd_plant_substeps_are_refused(line, word, tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(f'[robot]\nname = "paper-arm"\n[plant]\n{line}\n')
    done, seconds = ocr("run", str(path), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert word in one_line_error(done) and seconds < 30


def test_a_huge_integer_duration_in_a_file_is_one_line(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text('[experiment]\nduration = 99999999999999999999\n[robot]\nname = "paper-arm"\n')
    done, _ = ocr("run", str(path), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert "beyond the cap" in one_line_error(done)


def test_the_cap_is_raised_by_its_option():
    with pytest.raises(ConfigError, match="max-samples"):
        check_budget(2e4, 1e-3, nq=7, nv=7, m=3)  # 2e7 samples
    budget = check_budget(2e4, 1e-3, nq=7, nv=7, m=3, max_samples=3 * MAX_SAMPLES)
    assert budget.samples == 20_000_001


def _read_only_folder(tmp_path: Path) -> Path:
    os.chmod(tmp_path, 0o777)
    folder = tmp_path / "ro"
    folder.mkdir()
    os.chmod(folder, 0o555)
    return folder


@pytest.mark.parametrize("target", ["out", "html", "html-missing", "sweep"])
def test_unwritable_outputs_fail_before_the_run(target, open_tmp, unprivileged):
    ro = _read_only_folder(open_tmp)
    work = open_tmp / "work"
    work.mkdir()
    os.chmod(work, 0o777)
    if target == "out":
        argv = ["run", "paper-arm", "--duration", "30", "--out", str(ro / "res")]
    elif target == "html":
        argv = ["run", "paper-arm", "--duration", "30", "--out", str(work / "res"),
                "--html", str(ro / "x.html")]
    elif target == "html-missing":
        argv = ["run", "paper-arm", "--duration", "30", "--out", str(work / "res"),
                "--html", str(work / "missing" / "x.html")]
    else:
        argv = ["sweep", "paper-vs-redundant", "--out", str(ro / "study")]
    done, seconds = ocr(*argv, "--quiet", cwd=work, demote=unprivileged)
    message = one_line_error(done)
    assert ("cannot write" in message or "does not exist" in message), message
    assert seconds < 20, f"took {seconds:.1f} s: the run was simulated before the check"
    assert not (work / "res").exists()


def test_numerical_trouble_is_one_divergence_message_without_numpy_warnings(tmp_path):
    path = tmp_path / "wild.toml"
    path.write_text('[experiment]\nduration = 1.0\n[robot]\nname = "planar-3dof"\n'
                    '[control]\ntorque_limit = 1e300\n[pid]\nkp = 1e308\n'
                    '[[controllers]]\ntype = "pid+oc"\n')
    done, _ = ocr("run", str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-plots",
                  cwd=tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "encountered in" not in done.stderr, done.stderr
    warned = [line for line in done.stderr.splitlines() if "warning" in line]
    assert len(warned) == 1 and "unstable as sampled" in warned[0], done.stderr  # the cause
    diverged = [line for line in done.stderr.splitlines() if "t = " in line]
    assert len(diverged) == 1, done.stderr
    assert "diverged" in done.stdout
