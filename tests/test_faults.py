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


def _default_signals() -> None:
    """``preexec_fn``: SIGHUP, SIGTERM and SIGINT at their defaults, as in a terminal (a suite
    started under ``nohup`` would otherwise hand its SIG_IGN on, and ocr rightly keeps an
    ignored signal ignored)."""
    for sig in (signal.SIGHUP, signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, signal.SIG_DFL)


def spawn(*args: str, cwd: Path | None = None, **kwargs) -> subprocess.Popen:
    """Start ``python -m ocr.cli ARGS`` without waiting (stdout/stderr to pipes), with the
    signals at their defaults (:func:`_default_signals`)."""
    kwargs.setdefault("preexec_fn", _default_signals)
    env = kwargs.pop("env", ENV)
    return subprocess.Popen([sys.executable, "-m", "ocr.cli", *args], cwd=cwd, env=env,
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


def files_of(folder: Path) -> dict[str, bytes]:
    """Name → content of the files in a folder (but the lock file, which holds the last PID)."""
    return {p.name: p.read_bytes() for p in folder.iterdir()
            if p.is_file() and p.name != ".ocr.lock"}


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
    # The run budget would refuse 1e9 s in one line (a ConfigError); raised, the cap lets the
    # run reach the log allocation, which fails with a MemoryError: not an OcrError.
    study = study_file(tmp_path, "bad", '"experiment.duration" = [0.2, 1e9, 0.3]',
                       '"experiment.max_samples" = 1000000000000000')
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


def _live_workers(proc: subprocess.Popen) -> list[psutil.Process]:
    """The pool workers of a sweep that are alive (not the resource tracker)."""
    out = []
    try:
        children = psutil.Process(proc.pid).children()
    except psutil.Error:
        return out
    for child in children:
        try:
            if (child.status() != psutil.STATUS_ZOMBIE
                    and "resource_tracker" not in " ".join(child.cmdline())):
                out.append(child)
        except psutil.Error:
            pass
    return out


def test_a_run_whose_worker_is_killed_twice_is_an_error_row_and_the_others_run(tmp_path):
    """The out-of-memory killer, as `kill -9` of the worker running the long run: retried alone
    once, then recorded as an error; the study goes on (today: BrokenProcessPool traceback)."""
    study = study_file(tmp_path, "oom", '"experiment.duration" = [0.2, 150.0, 0.3, 0.25]')
    out = tmp_path / "out"
    proc = spawn("sweep", str(study), "--out", str(out), "--workers", "2", "--quiet")
    seen: set[int] = set()
    try:
        deadline = time.monotonic() + 60
        for _ in range(2):  # in the pool, then alone
            while time.monotonic() < deadline and proc.poll() is None:
                fresh = [w for w in _live_workers(proc) if w.pid not in seen]
                rows = csv_rows(out) if (out / "results.csv").exists() else []
                if len(rows) >= 3 and fresh:
                    break
                time.sleep(0.05)
            time.sleep(0.5)
            workers = [w for w in _live_workers(proc) if w.pid not in seen]
            if proc.poll() is not None or not workers:
                break  # the sweep gave up (today: a BrokenProcessPool traceback)
            busy = max(workers, key=lambda w: w.cpu_times().user)  # the one running 150 s
            seen.update(w.pid for w in workers)
            busy.kill()
        _, err = proc.communicate(timeout=60)
    finally:
        kill_all([proc.pid, *seen])
    assert proc.returncode == 1 and "Traceback" not in err, err
    rows = {float(r["experiment.duration"]): r for r in csv_rows(out)}
    assert [rows[d]["status"] for d in (0.2, 0.3, 0.25)] == ["completed"] * 3
    assert rows[150.0]["status"] == "error" and "WorkerDied" in rows[150.0]["message"]


# -- 2. a results folder has one writer -----------------------------------------------------------

def _wait_for_lock_holder(out: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    """Until ``proc`` holds the folder's lock (it returns as soon as it does; the bound is for a
    loaded machine: with 30 s the killed-sweep test failed once, its message not kept)."""
    deadline = time.monotonic() + timeout
    lock = out / ".ocr.lock"
    while time.monotonic() < deadline and proc.poll() is None:
        if lock.exists() and lock.read_text().strip() == str(proc.pid):
            return
        time.sleep(0.02)
    code = proc.poll()
    said = proc.stderr.read() if code is not None and proc.stderr else ""
    raise AssertionError(f"the first sweep never locked {out} (exit {code}): {said}")


@pytest.mark.slow
def test_a_second_sweep_into_the_same_folder_is_refused_naming_the_first(tmp_path):
    study = study_file(tmp_path, "long", '"experiment.duration" = [30.0, 30.1, 30.2, 30.3]')
    out = tmp_path / "out"
    first = spawn("sweep", str(study), "--out", str(out), "--quiet")
    try:
        _wait_for_lock_holder(out, first)
        second = ocr("sweep", str(study), "--out", str(out), "--quiet")
        one_error_line(second, str(out), f"PID {first.pid}", "--out")
        assert first.wait(timeout=120) == 0, first.stderr.read()
    finally:
        kill_all([first.pid])
    rows = csv_rows(out)
    assert len(rows) == len({r["run_id"] for r in rows}) == 4


def test_the_lock_of_a_killed_sweep_is_released_by_the_kernel(tmp_path):
    study = study_file(tmp_path, "long", '"experiment.duration" = [30.0, 30.1, 30.2, 30.3]')
    out = tmp_path / "out"
    first = spawn("sweep", str(study), "--out", str(out), "--quiet")
    _wait_for_lock_holder(out, first)
    first.kill()
    first.wait()
    proc = ocr("sweep", str(study), "--out", str(out), "--quiet", "--duration", "0.2")
    assert proc.returncode == 0, proc.stderr


# -- 3. a folder holds one study ------------------------------------------------------------------

@pytest.mark.slow
def test_another_study_with_the_same_columns_is_refused(tmp_path):
    one = study_file(tmp_path, "one", '"experiment.duration" = [0.2]')
    two = study_file(tmp_path, "two", '"experiment.duration" = [0.3]')
    out = tmp_path / "out"
    assert ocr("sweep", str(one), "--out", str(out), "--quiet").returncode == 0
    before = files_of(out)
    one_error_line(ocr("sweep", str(two), "--out", str(out), "--quiet"), "'one'", "--out")
    assert files_of(out) == before
    # the same study again resumes; edited (one more value) it keeps its folder and rows
    assert "1 already done" in ocr("sweep", str(one), "--out", str(out), "--quiet").stdout
    one = study_file(tmp_path, "one", '"experiment.duration" = [0.2, 0.25]')
    proc = ocr("sweep", str(one), "--out", str(out), "--quiet")
    assert proc.returncode == 0 and "1 already done, 1 executed" in proc.stdout, proc.stderr
    # a different study under the same name (none of the runs in common) is refused
    other = tmp_path / "elsewhere"
    other.mkdir()
    imposter = study_file(other, "one", '"experiment.duration" = [0.35]')
    one_error_line(ocr("sweep", str(imposter), "--out", str(out), "--quiet"), "another study")


def test_a_users_own_study_toml_is_never_overwritten(tmp_path):
    study = study_file(tmp_path, "mine", '"experiment.duration" = [0.2]')
    out = tmp_path / "out"
    out.mkdir()
    (out / "study.toml").write_text("# my notes, not ocr's\n", encoding="utf-8")
    one_error_line(ocr("sweep", str(study), "--out", str(out), "--quiet"), "study.toml",
                   "not written by ocr")
    assert (out / "study.toml").read_text(encoding="utf-8") == "# my notes, not ocr's\n"
    assert not (out / "results.csv").exists()
    # the study file itself in the folder it writes to is fine (nothing to replace)
    proc = ocr("sweep", "mine.toml", "--out", ".", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "mine.toml").read_text(encoding="utf-8") == study.read_text("utf-8")


def test_a_study_is_not_written_into_an_ocr_run_results_folder(tmp_path):
    run = tmp_path / "run"
    proc = ocr("run", "paper-arm", "--controller", "pid", "--duration", "0.2", "--no-plots",
               "--quiet", "--out", str(run))
    assert proc.returncode == 0, proc.stderr
    before = sorted(p.name for p in run.iterdir())
    study = study_file(tmp_path, "s", '"experiment.duration" = [0.2]')
    one_error_line(ocr("sweep", str(study), "--out", str(run), "--quiet"), "ocr run")
    assert sorted(p.name for p in run.iterdir()) == before


# -- 9. large URDFs are refused before Pinocchio sees them ---------------------------------------

def chain_urdf(path: Path, joints: int, joint_type: str = "revolute") -> Path:
    """A serial chain of ``joints`` joints (and joints + 1 links)."""
    inertial = ('<inertial><mass value="1"/><origin xyz="0 0 0.05"/><inertia ixx="0.01" ixy="0" '
                'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')
    limit = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'
    parts = ['<robot name="chain">']
    parts += [f'<link name="l{i}">{inertial}</link>' for i in range(joints + 1)]
    parts += [f'<joint name="j{i}" type="{joint_type}"><parent link="l{i}"/><child link="l{i + 1}"'
              f'/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>{limit}</joint>' for i in range(joints)]
    path.write_text("".join(parts) + "</robot>", encoding="utf-8")
    return path


@pytest.mark.parametrize("command", ["inspect", "verify"])
def test_a_urdf_beyond_the_joint_cap_is_refused_in_one_line_and_fast(tmp_path, command):
    urdf = chain_urdf(tmp_path / "chain.urdf", 300)
    start = time.monotonic()
    one_error_line(ocr(command, str(urdf)), "300 movable joints", "at most 256", "OCR_MAX_JOINTS")
    assert time.monotonic() - start < 10  # today: 5 s and 1.5 GB, then a 300-row table


def test_a_4000_link_chain_is_refused_instead_of_crashing_the_parser(tmp_path):
    urdf = chain_urdf(tmp_path / "long.urdf", 4000)
    one_error_line(ocr("inspect", str(urdf)), "4000 movable joints")  # today: SIGSEGV, exit 139
    urdf = chain_urdf(tmp_path / "fixed.urdf", 4000, "fixed")
    text = urdf.read_text(encoding="utf-8").replace(
        '<joint name="j3999" type="fixed">', '<joint name="j3999" type="revolute">')
    urdf.write_text(text, encoding="utf-8")
    one_error_line(ocr("inspect", str(urdf)), "4001 links")


def test_the_joint_cap_is_set_by_OCR_MAX_JOINTS():
    proc = ocr("inspect", "paper-arm", env={**ENV, "OCR_MAX_JOINTS": "1"})
    one_error_line(proc, "2 movable joints (at most 1)")
    assert ocr("inspect", "paper-arm", env={**ENV, "OCR_MAX_JOINTS": "2"}).returncode == 0
    one_error_line(ocr("inspect", "paper-arm", env={**ENV, "OCR_MAX_JOINTS": "many"}),
                   "OCR_MAX_JOINTS")


# -- 10. other inputs that escaped as tracebacks or silence --------------------------------------

def _paper_with(text_edit, declaration: str | None = None) -> str:
    text = PAPER_URDF.read_text(encoding="utf-8")
    if declaration is not None:
        text = text.replace('<?xml version="1.0"?>', declaration)
    return text_edit(text)


def _rename_link1(text: str) -> str:
    return text.replace('name="link1"', 'name="lien_\u00e9"').replace('link="link1"',
                                                                     'link="lien_\u00e9"')


def test_utf16_and_latin1_urdfs_are_decoded_per_bom_and_declaration(tmp_path):
    u16 = tmp_path / "u16.urdf"
    u16.write_bytes(_paper_with(_rename_link1, '<?xml version="1.0" encoding="UTF-16"?>')
                    .encode("utf-16"))  # with a BOM
    latin = tmp_path / "latin.urdf"
    latin.write_bytes(_paper_with(_rename_link1, '<?xml version="1.0" encoding="ISO-8859-1"?>')
                      .encode("latin-1"))
    for urdf in (u16, latin):
        proc = ocr("inspect", str(urdf), "--frame", "lien_\u00e9")
        assert proc.returncode == 0, proc.stderr
        assert "lien_\u00e9" in proc.stdout
    bare = tmp_path / "bare.urdf"  # Latin-1 bytes, no declaration: refused, naming the way out
    bare.write_bytes(_paper_with(_rename_link1).encode("latin-1"))
    one_error_line(ocr("inspect", str(bare)), "not UTF-8", "encoding=")


def test_a_nan_lock_value_is_refused_before_the_cxx_parser():
    one_error_line(ocr("inspect", "paper-arm", "--lock", "joint1=nan"), "joint1", "finite")


def test_an_unlocked_mimic_joint_is_named_in_one_warning_and_a_locked_one_is_not(tmp_path):
    urdf = tmp_path / "mimic.urdf"
    text = PAPER_URDF.read_text(encoding="utf-8")
    head, sep, tail = text.partition('<joint name="joint2" type="revolute">')
    urdf.write_text(head + sep + '<mimic joint="joint1" multiplier="1"/>' + tail, "utf-8")
    proc = ocr("inspect", str(urdf))
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("ocr: warning: "), proc.stderr
    assert "joint2" in proc.stderr and "mimic" in proc.stderr and "--lock joint2" in proc.stderr
    proc = ocr("inspect", str(urdf), "--lock", "joint2=0", "--axes", "x")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_an_inertia_violating_the_triangle_inequality_warns_in_one_line(tmp_path):
    urdf = tmp_path / "tri.urdf"
    urdf.write_text(PAPER_URDF.read_text(encoding="utf-8").replace('ixx="8.4e-05"', 'ixx="0.02"'),
                    encoding="utf-8")
    proc = ocr("inspect", str(urdf))
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("ocr: warning: "), proc.stderr
    assert "link2" in proc.stderr and "I1 + I2 >= I3" in proc.stderr
    assert ocr("inspect", str(PAPER_URDF)).stderr == ""


@pytest.mark.parametrize(("garbage", "says"), [(bytes(range(256)) * 4, "not a text CSV"),
                                               (b"run_id,index\n\0\0\0,1\n", "NUL bytes")])
def test_a_binary_or_corrupt_results_csv_on_resume_is_one_line(tmp_path, garbage, says):
    study = study_file(tmp_path, "s", '"experiment.duration" = [0.2]')
    out = tmp_path / "out"
    assert ocr("sweep", str(study), "--out", str(out), "--quiet").returncode == 0
    (out / "results.csv").write_bytes(garbage)
    one_error_line(ocr("sweep", str(study), "--out", str(out), "--quiet"), "results.csv", says)
    assert (out / "results.csv").read_bytes() == garbage  # left as it was


# -- 4. workers die with their parent ------------------------------------------------------------

LONG_RUNS = '"experiment.duration" = [150.0, 150.1, 150.2, 150.3]'  # a few seconds each


def _busy_workers(proc: subprocess.Popen, count: int, timeout: float = 60) -> list[int]:
    """The PIDs of every descendant once ``count`` worker processes run (resource tracker too)."""
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        children = parent.children(recursive=True)
        workers = [c for c in children if "resource_tracker" not in " ".join(c.cmdline())]
        if len(workers) >= count:
            time.sleep(1.0)  # let them start their runs
            return [c.pid for c in parent.children(recursive=True)]
        time.sleep(0.1)
    raise AssertionError(f"no {count} workers under {proc.pid} (exit {proc.poll()})")


def test_sigterm_of_a_sweep_stops_its_workers_like_ctrl_c(tmp_path):
    study = study_file(tmp_path, "long", LONG_RUNS)
    proc = spawn("sweep", str(study), "--out", str(tmp_path / "out"), "--workers", "2",
                 "--quiet")
    children = _busy_workers(proc, 2)
    try:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 130
        assert "ocr: interrupted" in proc.stderr.read()
        assert wait_gone(children, 5) == []
    finally:
        kill_all([proc.pid, *children])


def test_workers_and_resource_tracker_exit_after_sigkill_of_the_sweep(tmp_path):
    study = study_file(tmp_path, "long", LONG_RUNS)
    proc = spawn("sweep", str(study), "--out", str(tmp_path / "out"), "--workers", "2",
                 "--quiet")
    children = _busy_workers(proc, 2)
    try:
        proc.kill()
        proc.wait()
        assert wait_gone(children, 5) == [], [psutil.Process(p).cmdline() for p in children
                                              if _alive(p)]
    finally:
        kill_all(children)


def _dask(*args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "distributed.cli." + args[0], *args[1:]],
                            env={**ENV, **(env or {})}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _scheduler(tmp_path: Path, env: dict | None = None) -> tuple[subprocess.Popen, str]:
    """A Dask scheduler on 127.0.0.1 and its address."""
    import json

    address_file = tmp_path / "scheduler.json"
    scheduler = _dask("dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                      "--dashboard-address", ":0", "--scheduler-file", str(address_file),
                      env=env)
    deadline = time.monotonic() + 60
    while not address_file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return scheduler, json.loads(address_file.read_text())["address"]


@pytest.mark.slow
def test_a_run_that_kills_its_dask_worker_is_an_error_row(tmp_path):
    pytest.importorskip("distributed")
    scheduler, address = _scheduler(
        tmp_path, {"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
    nanny = sweep = None
    try:
        nanny = _dask("dask_worker", address, "--nthreads", "1", "--dashboard-address", ":0")
        study = study_file(tmp_path, "dask", '"experiment.duration" = [0.2, 0.3, 150.0]')
        out = tmp_path / "out"
        sweep = spawn("sweep", str(study), "--out", str(out), "--scheduler", address, "--quiet")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and sweep.poll() is None and not (
                (out / "results.csv").exists() and len(csv_rows(out)) >= 2):
            time.sleep(0.1)
        time.sleep(1.0)  # the worker is in the 150 s run
        for worker in psutil.Process(nanny.pid).children():  # the worker process, not the nanny
            if "resource_tracker" not in " ".join(worker.cmdline()):
                worker.kill()
        _, err = sweep.communicate(timeout=60)
        assert sweep.returncode == 1 and "Traceback" not in err, err
        rows = {r["experiment.duration"]: r for r in csv_rows(out)}
        assert rows["0.2"]["status"] == rows["0.3"]["status"] == "completed"
        assert rows["150.0"]["status"] == "error" and "WorkerDied" in rows["150.0"]["message"]
    finally:
        kill_all([p.pid for p in (scheduler, nanny, sweep) if p is not None])


@pytest.mark.slow
def test_a_dask_study_whose_workers_all_died_fails_in_one_line_keeping_its_rows(tmp_path):
    pytest.importorskip("distributed")
    scheduler, address = _scheduler(tmp_path)
    worker = sweep = None
    try:
        deadline = time.monotonic() + 60
        worker = _dask("dask_worker", address, "--nthreads", "1", "--no-nanny",
                       "--dashboard-address", ":0")
        study = study_file(tmp_path, "dask", '"experiment.duration" = [0.2, 150.0, 150.1]')
        out = tmp_path / "out"
        sweep = subprocess.Popen(
            [sys.executable, "-m", "ocr.cli", "sweep", str(study), "--out", str(out),
             "--scheduler", address, "--quiet"], env={**ENV, "OCR_DASK_NO_WORKER_TIMEOUT": "2"},
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while time.monotonic() < deadline and not (
                (out / "results.csv").exists() and len(csv_rows(out)) >= 1):
            time.sleep(0.1)
        worker.kill()
        start = time.monotonic()
        _, err = sweep.communicate(timeout=60)
        assert time.monotonic() - start < 30
        lines = err.strip().splitlines()
        assert sweep.returncode == 2 and len(lines) == 1, err
        assert "no worker" in lines[0] and "dask worker" in lines[0]
        assert [r["experiment.duration"] for r in csv_rows(out)] == ["0.2"]
    finally:
        kill_all([p.pid for p in (scheduler, worker, sweep) if p is not None])


# -- 7. the meshcat server leaves with its parent -----------------------------------------------

@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "res"
    proc = ocr("run", "paper-arm", "--controller", "pid", "--duration", "0.3", "--no-plots",
               "--quiet", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _viewer_url(proc: subprocess.Popen, timeout: float = 60) -> str:
    import selectors

    deadline, text = time.monotonic() + timeout, ""
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline and proc.poll() is None:
            if sel.select(timeout=0.2):
                text += os.read(proc.stdout.fileno(), 4096).decode()
                for word in text.split():
                    if word.startswith("http://127.0.0.1:") and word.endswith("/static/"):
                        return word
    raise AssertionError(f"no viewer URL from ocr replay: {text!r} (exit {proc.poll()})")


def _replay(run_folder: Path) -> tuple[subprocess.Popen, str, list[int]]:
    """``ocr replay`` of the folder: the process, the viewer URL and the server's PIDs."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw")
    port = 7450 + 50 * (int(worker) if worker.isdigit() else 0)  # one range per xdist worker
    proc = spawn("replay", str(run_folder), "--port", str(port))
    try:
        url = _viewer_url(proc)
        servers = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    except BaseException:
        kill_all([proc.pid, *(c.pid for c in psutil.Process(proc.pid).children(recursive=True))])
        raise
    assert servers
    return proc, url, servers


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL],
                         ids=["SIGTERM", "SIGHUP", "SIGKILL"])
def test_the_meshcat_server_exits_once_its_parent_is_gone(run_folder, sig):
    proc, _, servers = _replay(run_folder)
    try:
        proc.send_signal(sig)
        proc.wait(timeout=30)
        assert wait_gone(servers, 5) == []
    finally:
        kill_all([proc.pid, *servers])


def test_the_bare_url_redirects_to_the_viewer_page(run_folder):
    import urllib.request

    proc, url, servers = _replay(run_folder)
    try:
        with urllib.request.urlopen(url.removesuffix("static/"), timeout=10) as reply:
            assert reply.status == 200 and reply.url == url  # today: 400, "Can Upgrade only..."
            assert b"<html" in reply.read().lower()
    finally:
        kill_all([proc.pid, *servers])


# -- 13. shareable recordings embed only the URDF's own meshes -----------------------------------

def _embedded(html: str) -> bytes:
    """Everything base64-encoded in a recording (its meshcat commands), decoded."""
    import base64
    import binascii
    import re

    out = b""
    for match in re.finditer(r'"([A-Za-z0-9+/]{16,}={0,2})"', html):
        try:
            out += base64.b64decode(match.group(1), validate=True)
        except binascii.Error:
            pass
    return out


def test_a_recording_embeds_no_mesh_from_outside_the_urdfs_folder(tmp_path):
    tri = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n"
    (tmp_path / "private").mkdir()
    secret = tmp_path / "private" / "secret.obj"
    secret.write_text(tri + "# PRIVATE-MARKER-123\n", encoding="utf-8")
    (tmp_path / "arm" / "meshes").mkdir(parents=True)
    (tmp_path / "arm" / "meshes" / "ok.obj").write_text(tri + "# SHARED-MARKER-456\n", "utf-8")

    def visual(name: str) -> str:
        return f'<visual><geometry><mesh filename="{name}"/></geometry></visual>'

    text = PAPER_URDF.read_text(encoding="utf-8")
    text = text.replace('<link name="link1">', '<link name="link1">' + visual("meshes/ok.obj")
                        + visual("../private/secret.obj"), 1)
    text = text.replace('<link name="link2">', '<link name="link2">' + visual(str(secret)), 1)
    urdf = tmp_path / "arm" / "arm.urdf"
    urdf.write_text(text, encoding="utf-8")
    proc = ocr("run", str(urdf), "--controller", "pid", "--duration", "0.2", "--no-plots",
               "--quiet", "--out", str(tmp_path / "res"), "--html", str(tmp_path / "rec.html"))
    assert proc.returncode == 0, proc.stderr
    embedded = _embedded((tmp_path / "rec.html").read_text(encoding="utf-8"))
    assert b"SHARED-MARKER-456" in embedded and b"PRIVATE-MARKER-123" not in embedded
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("ocr: warning:")]
    assert len(warnings) == 1 and "secret.obj" in warnings[0] and "--html-any-mesh" in warnings[0]
    # explicitly allowed: embedded, no warning
    proc = ocr("replay", str(tmp_path / "res"), "--html", str(tmp_path / "all.html"),
               "--html-any-mesh")
    assert proc.returncode == 0 and "warning" not in proc.stderr, proc.stderr
    assert b"PRIVATE-MARKER-123" in _embedded((tmp_path / "all.html").read_text("utf-8"))


# -- 6. Ctrl-C while saving waits for the save; leftovers of a killed save are cleaned ----------

def _scratch(parent: Path) -> list[Path]:
    return [p for p in parent.iterdir() if p.name.startswith(".ocr-")]


def _start_and_wait_for_save(parent: Path, duration: str, first_sigint_at: int | None
                             ) -> subprocess.Popen:
    """``ocr run`` into parent/res; returns once its staging folder exists (the save started),
    after a first SIGINT ``first_sigint_at`` tenths of a second into the simulation (off a
    terminal there is no progress bar to watch), if asked. The process's stderr accumulates in
    ``proc.err``. The run is on the Python backend: the compiled loop simulates the 200 s of
    the Ctrl-C test in about 3 s, before the first SIGINT could reach it (found when it
    did)."""
    import threading

    proc = spawn("run", "paper-arm", "--controller", "pid", "--duration", duration,
                 "--no-plots", "--out", str(parent / "res"),
                 env={**ENV, "OCR_BACKEND": "python"})
    proc.err = []

    def read() -> None:
        while chunk := os.read(proc.stderr.fileno(), 4096):
            proc.err.append(chunk.decode(errors="replace"))

    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + 120
    cpu = 0.0
    if first_sigint_at is not None:
        import psutil

        process = psutil.Process(proc.pid)  # wait for the simulation: CPU time past the imports
        while time.monotonic() < deadline and proc.poll() is None:
            cpu = sum(process.cpu_times()[:2])
            if cpu > 2.5 + first_sigint_at / 10:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
    while time.monotonic() < deadline and not _scratch(parent) and proc.poll() is None:
        time.sleep(0.002)
    assert _scratch(parent), (f"the save never started (exit {proc.poll()}, {cpu:.1f} s of CPU "
                              f"when interrupted, SIGINT {signal.getsignal(signal.SIGINT)}): "
                              + "".join(proc.err)[-2000:])
    return proc


@pytest.mark.slow
def test_a_second_ctrl_c_while_saving_waits_for_the_save(tmp_path):
    proc = _start_and_wait_for_save(tmp_path, "200", first_sigint_at=20)
    proc.send_signal(signal.SIGINT)  # the second Ctrl-C, during the save
    assert proc.wait(timeout=60) == 130
    time.sleep(0.2)
    err = "".join(proc.err)
    assert err.count(f"ocr: saving the results to {tmp_path / 'res'}, please wait") == 1, err
    from ocr.experiments.results import read_results

    results = read_results(tmp_path / "res")
    assert 0 < results["pid"].t[-1] < 200  # what was computed before the first Ctrl-C
    assert _scratch(tmp_path) == []


@pytest.mark.slow
def test_the_leftover_of_a_save_killed_by_sigkill_is_cleaned_on_the_next_write(tmp_path):
    proc = _start_and_wait_for_save(tmp_path, "30", first_sigint_at=None)
    proc.kill()
    proc.wait()
    leftover = _scratch(tmp_path)
    assert leftover and not (tmp_path / "res").exists()
    live = tmp_path / f".ocr-{os.getpid()}-busy"  # a live process's save in progress: kept
    live.mkdir()
    old = time.time() - 3600
    os.utime(live, (old, old))
    proc = ocr("run", "paper-arm", "--controller", "pid", "--duration", "0.2", "--no-plots",
               "--quiet", "--out", str(tmp_path / "again"))
    assert proc.returncode == 0, proc.stderr
    assert _scratch(tmp_path) == [live]
