"""The newcomer's first hour, as tests: every shell command of the README runs, in order, in a
fresh copy of the repository; the README's library example and every code block of
docs/tutorial.md run and print what the documents show; progress output suits a log."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

README = REPO / "README.md"
TUTORIAL = REPO / "docs" / "tutorial.md"


def blocks(path: Path, language: str) -> list[str]:
    """The fenced code blocks of a Markdown file in one language, in order."""
    fence = re.compile(rf"^```{language}\n(.*?)^```", re.DOTALL | re.MULTILINE)
    return [m.group(1) for m in fence.finditer(path.read_text(encoding="utf-8"))]


def shell_commands(path: Path = README) -> list[str]:
    """The README's shell commands, one per line (comments and continuations joined)."""
    out = []
    for block in blocks(path, "bash"):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            command = line.split("  #")[0].strip()
            if command and not command.startswith("#"):
                out.append(command)
    return out


def test_the_readme_starts_with_the_two_commands():
    commands = shell_commands()
    assert commands[0].startswith("python3 -m venv .venv && . .venv/bin/activate && pip install "
                                  ".") and "ocr reproduce" in commands[0]
    assert commands[1] == 'pip install ".[dev]" && pytest'


def _fresh_copy(dest: Path) -> Path:
    """The tracked files of the repository (what a clone holds), copied into ``dest``."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for name in filter(None, files):
        source = REPO / name
        if source.is_file():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    return dest


TEST_COMMAND = 'pip install ".[dev]" && pytest'
COLLECT_ONLY = 'pip install ".[dev]" && pytest --collect-only -q -m ""'
"""What the README test runs in place of the test command: the install, and a collection of
every test (slow ones too) that must import and parametrise without an error. The suite itself
is this run; running it again inside itself would double its time."""


@pytest.mark.slow
def test_every_readme_command_runs_in_order_in_a_fresh_copy(open_tmp):
    """The newcomer: each shell command of the README, in order, in one shell, in a fresh copy
    of the repository (the test command as :data:`COLLECT_ONLY`). A non-zero exit or a traceback
    fails; the fresh copy collects as many tests as this checkout."""
    work = _fresh_copy(open_tmp / "ocr")
    for folder in [work, *(p for p in work.rglob("*") if p.is_dir())]:
        os.chmod(folder, 0o755)
    commands = shell_commands()
    assert TEST_COMMAND in commands
    run = [COLLECT_ONLY if c == TEST_COMMAND else c for c in commands]
    script = "set -e\n" + "".join(f"echo '$ {c}'\n{c}\n" for c in run)
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep)
                                  if not p.startswith(sys.prefix))
    done = subprocess.run(["bash", "-c", script], cwd=work, env=env, capture_output=True,
                          text=True, timeout=1500)
    log = done.stdout + done.stderr
    ran = [line[2:] for line in done.stdout.splitlines() if line.startswith("$ ")]
    noise = ("WARNING: Location", "[notice]")  # pip's index and upgrade notices
    tail = "\n".join(line for line in log.splitlines()
                     if not line.startswith(noise))[-4000:]
    assert done.returncode == 0, f"README command failed: {ran[-1] if ran else '?'}\n{tail}"
    assert "Traceback" not in log, tail
    for command in run:
        assert f"$ {command}" in done.stdout
    collected = re.search(r"^(\d+) tests collected", done.stdout, re.MULTILINE)
    here = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", ""],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    expected = re.search(r"^(\d+) tests collected", here.stdout, re.MULTILINE)
    assert collected and expected and collected.group(1) == expected.group(1), tail


def test_progress_off_a_terminal_is_a_line_per_run(tmp_path):
    done = subprocess.run([sys.executable, "-m", "ocr.cli", "reproduce", "--duration", "1",
                           "--out", str(tmp_path / "p"), "--no-plots"], capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if "simulated in" in line]
    assert [line.split(":")[0] for line in lines] == ["pid", "pid+oc"]


def _run_python(code: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(REPO),
                                          "MPLBACKEND": "Agg"}, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def _printed(markdown_after_block: str) -> str | None:
    """The ```text block right after a python block: what it prints."""
    m = re.match(r"\s*```text\n(.*?)^```", markdown_after_block, re.DOTALL | re.MULTILINE)
    return m.group(1) if m else None


def _python_blocks_with_output(path: Path) -> list[tuple[str, str | None]]:
    text = path.read_text(encoding="utf-8")
    out = []
    for m in re.finditer(r"^```python\n(.*?)^```", text, re.DOTALL | re.MULTILINE):
        out.append((m.group(1), _printed(text[m.end():])))
    return out


def _same_output(got: str, shown: str) -> bool:
    """Equal text, numbers compared to the digits shown."""
    number = r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?"
    if re.sub(number, "#", got.strip()) != re.sub(number, "#", shown.strip()):
        return False
    for a, b in zip(re.findall(number, got), re.findall(number, shown), strict=True):
        digits = len(b.split("e")[0].replace("-", "").replace(".", "").lstrip("0")) or 1
        if abs(float(a) - float(b)) > 1.01 * 10 ** (-digits + 1) * max(abs(float(b)), 1e-300):
            return False
    return True


@pytest.mark.slow
def test_the_readme_library_example_prints_what_the_readme_shows(tmp_path):
    (code, shown), = _python_blocks_with_output(README)
    assert shown is not None, "the README's example needs its output in a ```text block"
    got = _run_python(code, tmp_path)
    assert _same_output(got, shown), f"README example printed:\n{got}\nthe README shows:\n{shown}"


@pytest.mark.slow
def test_the_tutorial_runs_block_by_block_and_prints_what_it_shows(tmp_path):
    pieces = _python_blocks_with_output(TUTORIAL)
    assert len(pieces) >= 4
    code = ""
    marker = "print('---- block ----')\n"
    for block, _ in pieces:
        code += marker + block
    got = _run_python(code, tmp_path).split("---- block ----\n")[1:]
    assert len(got) == len(pieces)
    for i, ((_, shown), printed) in enumerate(zip(pieces, got, strict=True)):
        if shown is not None:
            assert _same_output(printed, shown), (f"tutorial block {i + 1} printed:\n{printed}\n"
                                                  f"the tutorial shows:\n{shown}")


def test_the_tutorial_shell_commands_run(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for command in shell_commands(TUTORIAL):
        done = subprocess.run(["bash", "-c", command], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0 and "Traceback" not in done.stderr, (command, done.stderr)
