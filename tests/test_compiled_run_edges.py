"""The whole compiled run's edges (issue 21, ocr.sim.compiled_run): progress, divergence and Ctrl-C
(a real SIGINT in a subprocess) as in the Python loop; what runs the Python loop and why; no
extension; the experiment key ``[control] backend``. The agreement tests are in
tests/test_compiled_run.py.

Tests that need the extension skip when it is absent, and fail under CI (which builds it).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from test_compiled_run import _same, _setup

from ocr.control.registry import build_controller
from ocr.exceptions import ConfigError, DivergenceError
from ocr.sim.plant import Plant
from ocr.sim.simulate import simulate

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    """These tests choose the backend themselves, also in CI's OCR_BACKEND=python pass."""
    monkeypatch.delenv("OCR_BACKEND", raising=False)


def test_progress_and_the_chunks_are_the_python_loops(compiled):
    calls: dict[str, list] = {}
    for backend in ("python", "compiled"):
        arm, ctrl, plant, kin, trajectory = _setup("paper-arm", "pid+oc", backend)
        seen: list = []
        simulate(plant, ctrl, trajectory, 1.2345, arm.q_home, task_position=kin.position,
                 progress=lambda k, n, seen=seen: seen.append((k, n)))
        calls[backend] = seen
    assert calls["python"] == calls["compiled"]
    assert calls["python"][:3] == [(1, 1235), (501, 1235), (1001, 1235)]


def test_a_divergence_stops_or_raises_as_in_the_python_loop(compiled):
    """A tiny max_velocity: the state check fails after the same sample, with the same text."""
    out = {}
    for backend in ("python", "compiled"):
        arm, ctrl, plant, kin, trajectory = _setup("panda", "pid+g+oc", backend)
        res = simulate(plant, ctrl, trajectory, 1.0, arm.q_home, task_position=kin.position,
                       on_divergence="stop", max_velocity=0.05)
        out[backend] = res
        with pytest.raises(DivergenceError, match="joint velocity ran away"):
            arm, ctrl, plant, kin, trajectory = _setup("panda", "pid+g+oc", backend)
            simulate(plant, ctrl, trajectory, 1.0, arm.q_home, task_position=kin.position,
                     max_velocity=0.05)
    py, cc = out["python"], out["compiled"]
    assert py.status == "diverged" and 1 < len(py.t) < 1001
    assert cc.meta["loop"] == "compiled"
    _same(py, cc, "diverged")


@pytest.mark.parametrize("what", ["plant", "controller", "task_position"])
def test_what_is_not_compiled_runs_the_python_loop_with_its_reason(compiled, what):
    arm, ctrl, plant, kin, trajectory = _setup("paper-arm", "pid", "compiled")
    kwargs: dict = {"task_position": kin.position}
    if what == "plant":
        plant = Plant(arm.model, substeps=2, backend="python")
        reason = "the Python plant backend"
    elif what == "controller":
        ctrl = build_controller(arm, {"type": "osc"})
        reason = "a OperationalSpaceController controller (not compiled)"
    else:
        kwargs["task_position"] = lambda q: kin.position(q)  # noqa: E731
        reason = "a task_position other than the library's"
    res = simulate(plant, ctrl, trajectory, 0.05, arm.q_home, **kwargs)
    assert res.meta == {"loop": "python", "loop_note": reason}


def test_without_the_extension_the_python_loop_runs(monkeypatch):
    """As an install without a compiler: everything on Python, the reason recorded."""
    import ocr.backend as ocr_backend

    monkeypatch.setattr(ocr_backend, "_load", lambda: (None, "not built", False))
    arm, ctrl, plant, kin, trajectory = _setup("paper-arm", "pid+g", "auto")
    assert ctrl.backend == plant.backend == "python"
    res = simulate(plant, ctrl, trajectory, 0.05, arm.q_home, task_position=kin.position)
    assert res.meta == {"loop": "python", "loop_note": "the compiled backend is unavailable"}
    assert res.status == "completed"


def test_ctrl_c_returns_the_samples_so_far(compiled, tmp_path):
    """A real SIGINT to a process in a long compiled run: status "interrupted", the samples so
    far, and the controller's state at the last of them."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent("""
        import sys
        import numpy as np
        sys.path.insert(0, sys.argv[1])  # the tests folder only: ocr is the installed one
        from test_compiled_run import _setup
        from ocr.sim.simulate import simulate
        arm, ctrl, plant, kin, trajectory = _setup("panda", "pid+g+oc", "compiled", bound=None)
        def progress(k, n):
            if k > 1000:
                print("running", flush=True)
        res = simulate(plant, ctrl, trajectory, 600.0, arm.q_home, task_position=kin.position,
                       progress=progress)
        print(res.status, len(res.t), res.meta["loop"], ctrl.state.samples, flush=True)
        print(res.message, flush=True)
    """), encoding="utf-8")
    # Not the checkout on the path: under CI the compiled extension is in the installed package,
    # and the checkout's ocr/ has none (the run would be refused, as it was once).
    env = {k: v for k, v in os.environ.items() if k != "OCR_BACKEND"}
    proc = subprocess.Popen([sys.executable, str(script), str(REPO / "tests")], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "running", proc.stderr.read() if proc.stderr else ""
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    lines = [line for line in out.splitlines() if line != "running"]
    status, samples, loop, state_samples = lines[0].split()
    assert (status, loop) == ("interrupted", "compiled"), err
    assert 1000 < int(samples) < 600_000 and int(state_samples) == int(samples)
    assert lines[1] == "interrupted by the user (Ctrl-C)"


def test_the_backend_key_is_validated_and_recorded(compiled, monkeypatch):
    import tomllib

    from ocr.experiments.config import parse_config
    from ocr.experiments.presets import default_config
    from ocr.experiments.runner import run_experiment
    from ocr.experiments.toml_writer import dumps_toml

    data = tomllib.loads(default_config("paper-arm", controllers=("pid", "pid+oc"),
                                        duration=0.05).text)
    for value, loop in (("python", "python"), ("compiled", "compiled"), ("auto", "compiled")):
        data["control"]["backend"] = value
        run = run_experiment(parse_config(dumps_toml(data), source="t.toml"))
        for res in run.results.values():
            assert res.meta["loop"] == loop
            assert res.meta["backend"]["requested"] == value
            assert res.meta["backend"]["controller"] == loop
        assert f'backend = "{value}"' in run.effective
    run = run_experiment(parse_config(dumps_toml(data), source="t.toml"), backend="python")
    assert all(r.meta["loop"] == "python" for r in run.results.values())
    assert 'backend = "python"' in run.effective
    monkeypatch.setenv("OCR_BACKEND", "python")  # still forces it
    run = run_experiment(parse_config(dumps_toml(data), source="t.toml"), backend="compiled")
    assert all(r.meta["loop"] == "python" for r in run.results.values())
    monkeypatch.delenv("OCR_BACKEND")
    data["control"]["backend"] = "fast"
    with pytest.raises(ConfigError) as info:
        parse_config(dumps_toml(data), source="t.toml")
    assert "\n" not in str(info.value) and "backend" in str(info.value)
    assert "'auto', 'python', 'compiled'" in str(info.value)
    with pytest.raises(ConfigError, match="backend = 'fast' must be one of"):
        run_experiment(parse_config(dumps_toml({**data, "control": {}}), source="t.toml"),
                       backend="fast")
