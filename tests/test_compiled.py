"""The compiled backend (issue 21): the compiled plant period against the Python one, the pin
version guard, the backend choice (argument and OCR_BACKEND), the CLI's line, and an install
without a compiler.

The tests that need the extension skip, with the reason, when it is not built (a source
checkout); under CI, which builds it, they fail instead.
"""

from __future__ import annotations

import os
import pickle
import re
import subprocess
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO, robot

import ocr
from ocr import backend as ocr_backend
from ocr.backend import BackendWarning, describe, resolve
from ocr.cli import main
from ocr.control import CartesianPID, PIDGains
from ocr.exceptions import BackendError, OcrError
from ocr.kinematics import TaskKinematics
from ocr.sim import Friction, JointLimits, Plant, simulate
from ocr.sim.trajectories import Circle

# paper-arm and planar-3dof (planar), panda (redundant), kinova and random-5 (continuous
# joints: nq != nv).
ARMS = ["paper-arm", "planar-3dof", "panda", "kinova", "random-5"]
RTOL = 1e-12


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    """These tests choose the backend themselves, also in CI's OCR_BACKEND=python pass."""
    monkeypatch.delenv("OCR_BACKEND", raising=False)


@pytest.fixture
def fake_install(monkeypatch):
    """Stand in an ``ocr/_native_info.py`` of one's choice: ``fake_install(BUILT=..., ...)``."""

    def install(**fields):
        info = types.ModuleType("ocr._native_info")
        info.__dict__.update({"BUILT": True, "REASON": "", "PIN_VERSION": pin.__version__,
                              **fields})
        monkeypatch.setitem(sys.modules, "ocr._native_info", info)
        monkeypatch.setattr(ocr, "_native_info", info, raising=False)
        monkeypatch.setattr(ocr_backend, "_warned", False)
        ocr_backend._load.cache_clear()

    yield install
    ocr_backend._load.cache_clear()


def _states_agree(a: np.ndarray, b: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.max(np.abs(a))))
    worst = float(np.max(np.abs(a - b))) / scale
    assert worst <= RTOL, f"{what}: relative difference {worst:.3g} > {RTOL:g}"


def _gravity(model: pin.Model, q: np.ndarray) -> np.ndarray:
    return pin.computeGeneralizedGravity(model, model.createData(), q).copy()


@pytest.mark.parametrize("name", ARMS)
def test_compiled_plant_steps_equal_the_python_ones(compiled, name):
    """Open loop, 1000 periods of 1 ms under gravity compensation plus a random torque: each
    step from the same state, and the two trajectories, within 1e-12 relative."""
    arm = robot(name)
    model = arm.model
    py, cc = Plant(model, backend="python"), Plant(model, backend="compiled")
    assert (py.backend, cc.backend) == ("python", "compiled")
    rng = np.random.default_rng(7)
    effort = np.asarray(arm.effort_limit, dtype=float)
    q_py = q_cc = arm.q_home.copy()
    v_py = v_cc = np.zeros(model.nv)
    for k in range(1000):
        tau = _gravity(model, q_py) + 0.05 * effort * rng.standard_normal(model.nv)
        one_q, one_v = cc.step(q_py, v_py, tau, 1e-3)  # the same start
        q_py, v_py = py.step(q_py, v_py, tau, 1e-3)
        _states_agree(q_py, one_q, f"{name} q, step {k}")
        _states_agree(v_py, one_v, f"{name} v, step {k}")
        q_cc, v_cc = cc.step(q_cc, v_cc, tau, 1e-3)  # its own trajectory
    assert q_cc.shape == (model.nq,) and v_cc.shape == (model.nv,)
    assert float(np.max(np.abs(v_py))) > 1e-3, "the arm should move"
    _states_agree(q_py, q_cc, f"{name} q after 1000 periods")
    _states_agree(v_py, v_cc, f"{name} v after 1000 periods")


@pytest.mark.parametrize("name", ["paper-arm", "panda", "kinova"])
def test_closed_loop_runs_agree_between_backends(compiled, name):
    """simulate() with a PID + gravity controller on a circle: the same run on both plants."""
    arm = robot(name)
    kin = TaskKinematics(arm)
    x0 = kin.position(arm.q_home)
    offset = np.zeros(arm.m)
    offset[0] = 0.02
    circle = Circle(x0 + offset, 0.02, np.pi, phase=np.pi)
    runs = {}
    for backend in ("python", "compiled"):
        ctrl = CartesianPID(arm, PIDGains.create(arm.m, kp=400, kd=30), sample_time=1e-3,
                            gravity_compensation=True)
        plant = Plant(arm.model, substeps=2, backend=backend)
        runs[backend] = simulate(plant, ctrl, circle, 0.5, arm.q_home,
                                 task_position=kin.position)
    py, cc = runs["python"], runs["compiled"]
    assert len(py.t) == len(cc.t) == 501
    _states_agree(py.q, cc.q, f"{name} q")
    _states_agree(py.v, cc.v, f"{name} v")
    _states_agree(py.tau, cc.tau, f"{name} tau")


def test_inputs_of_other_layouts_and_shapes(compiled):
    arm = robot("planar-3dof")
    py, cc = Plant(arm.model, backend="python"), Plant(arm.model, backend="compiled")
    q, v = arm.q_home.copy(), np.zeros(arm.nv)
    tau = np.arange(6.0)[::2]  # a strided view
    expected = py.step(q, v, tau, 1e-3)
    got = cc.step(q, v, tau, 1e-3)
    np.testing.assert_array_equal(expected[0], got[0])
    q_out, _ = cc.step(q, v, tau, 1e-3)
    q_out[:] = 99.0  # the caller's copy, not the plant's buffer
    np.testing.assert_array_equal(cc.step(q, v, tau, 1e-3)[0], expected[0])
    with pytest.raises((ValueError, TypeError)):
        cc.step(q, v, np.zeros(arm.nv + 1), 1e-3)


def test_plant_options_are_compiled(compiled):
    """Friction and end stops run in the compiled plant (tests/test_compiled_plant_torques.py
    compares them with the Python plant's); an inactive friction is no friction."""
    model = robot("paper-arm").model
    for kwargs in ({"friction": Friction(viscous=0.1)}, {"joint_limits": JointLimits()}):
        plant = Plant(model, backend="compiled", **kwargs)
        assert (plant.backend, plant.backend_note) == ("compiled", "")
    inactive = Plant(model, friction=Friction(viscous=0.0), backend="compiled")
    assert inactive.friction is None and not inactive._native.has_friction
    assert Plant(model).backend_note == ""


def test_a_compiled_plant_pickles(compiled):
    arm = robot("paper-arm")
    plant = Plant(arm.model, backend="compiled")
    again = pickle.loads(pickle.dumps(plant))
    assert again.backend == "compiled"
    q, v, tau = arm.q_home, np.zeros(arm.nv), np.ones(arm.nv)
    np.testing.assert_array_equal(plant.step(q, v, tau, 1e-3)[1],
                                  again.step(q, v, tau, 1e-3)[1])


def test_ocr_backend_forces_either_way(compiled, monkeypatch):
    model = robot("paper-arm").model
    assert Plant(model).backend == "compiled"  # auto
    monkeypatch.setenv("OCR_BACKEND", "python")
    assert Plant(model, backend="compiled").backend == "python"
    monkeypatch.setenv("OCR_BACKEND", "compiled")
    assert Plant(model, backend="python").backend == "compiled"
    monkeypatch.setenv("OCR_BACKEND", "Python ")  # case and spaces
    assert resolve("compiled") == "python"


def test_a_bad_backend_name_is_one_line(monkeypatch):
    model = robot("paper-arm").model
    with pytest.raises(BackendError, match=r"backend = 'fast' must be one of auto, python"):
        Plant(model, backend="fast")
    monkeypatch.setenv("OCR_BACKEND", "fast")
    with pytest.raises(OcrError, match=r"OCR_BACKEND = 'fast'"):
        Plant(model)


def test_compiled_when_unavailable_is_one_line_error(fake_install, monkeypatch):
    """Simulated: an install that did not build it (as without a compiler)."""
    fake_install(BUILT=False, REASON="no working C++ compiler at install")
    model = robot("paper-arm").model
    assert Plant(model).backend == "python"  # auto: no error, no warning
    with pytest.raises(BackendError) as info:
        Plant(model, backend="compiled")
    message = str(info.value)
    assert "\n" not in message and "no working C++ compiler" in message
    monkeypatch.setenv("OCR_BACKEND", "compiled")
    with pytest.raises(BackendError, match="OCR_BACKEND=compiled"):
        Plant(model, backend="python")
    assert describe() == ("compiled backend: no: not built at install: no working C++ "
                          "compiler at install")


def test_another_pin_than_the_build_one_falls_back_with_one_warning(fake_install):
    """Simulated: the extension was built against another pin (the libraries carry no version
    suffix, so it must not load): the Python backend runs, with one warning per process."""
    fake_install(PIN_VERSION="0.0.1")
    model = robot("paper-arm").model
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plants = [Plant(model), Plant(model), Plant(model, backend="auto")]
    assert [p.backend for p in plants] == ["python"] * 3
    ours = [w for w in caught if issubclass(w.category, BackendWarning)]
    assert len(ours) == 1, [str(w.message) for w in caught]
    assert f"built against pin 0.0.1 but pin {pin.__version__} is installed" in str(
        ours[0].message)
    assert describe().startswith("compiled backend: no: built against pin 0.0.1")
    with pytest.raises(BackendError, match="built against pin 0.0.1"):
        Plant(model, backend="compiled")


def test_version_and_inspect_say_which_backend(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"ocr {ocr.__version__}"
    assert out[1] == describe()
    assert re.fullmatch(r"compiled backend: (yes \(pin [\w.+-]+\)|no: .+)", out[1])
    assert main(["inspect", "paper-arm"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == describe()


def _sources(dest: Path) -> Path:
    """The repository's files that are tracked or new and not ignored, copied into ``dest``."""
    import shutil

    files = subprocess.run(["git", "ls-files", "-z", "-co", "--exclude-standard"], cwd=REPO,
                           capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, files):
        source = REPO / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    return dest


@pytest.mark.slow
def test_an_install_without_a_compiler_is_pure_python(tmp_path):
    """A real `pip install` into a fresh venv with the compiler hidden (CXX=/bin/false): it
    succeeds, says so in one line, and the installed ocr imports, runs the Python plant and says
    why in `ocr --version`. The venv reuses this interpreter's packages for ocr's dependencies
    (a .pth file), so only ocr itself is installed, with its build requirements."""
    src = _sources(tmp_path / "src")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    # venv's own site-packages first, this interpreter's (for the dependencies, pip) after it.
    site = next(venv.glob("lib/python*/site-packages"))
    ours = [p for p in sys.path if p.endswith("site-packages")]
    (site / "zz_ocr_test_deps.pth").write_text(  # addsitedir: their .pth files too (cmeel's)
        "import site; " + "; ".join(f"site.addsitedir({p!r})" for p in ours) + "\n")
    python = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "OCR_BACKEND")}
    env.update(CXX="/bin/false", CC="/bin/false", PIP_DISABLE_PIP_VERSION_CHECK="1")
    done = subprocess.run([str(python), "-m", "pip", "install", "-v", "--no-deps",
                           "--ignore-installed", str(src)], env=env, capture_output=True,
                          text=True, timeout=1200)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    lines = [line.strip() for line in log.splitlines()
             if line.strip().startswith("ocr: the compiled backend")]
    assert lines == ["ocr: the compiled backend is not built (no working C++ compiler at "
                     "install): installed the pure-Python backend"], log[-4000:]
    code = ("import ocr, ocr.sim, pinocchio\n"
            "from ocr.robots import load_robot\n"
            f"assert ocr.__file__.startswith({str(venv)!r}), ocr.__file__\n"
            "arm = load_robot('paper-arm')\n"
            "plant = ocr.sim.Plant(arm.model)\n"
            "q, v = plant.step(arm.q_home, arm.q_home * 0, arm.q_home * 0 + 1, 1e-3)\n"
            "print(plant.backend, bool((abs(v) > 0).any()))\n")
    run = subprocess.run([str(python), "-c", code], env=env, capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.split() == ["python", "True"]
    version = subprocess.run([str(venv / "bin" / "ocr"), "--version"], env=env,
                             capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert version.returncode == 0, version.stderr
    assert version.stdout.splitlines()[1] == ("compiled backend: no: not built at install: no "
                                              "working C++ compiler at install")
    forced = subprocess.run([str(venv / "bin" / "ocr"), "run", "paper-arm", "--duration",
                             "0.01", "--out", str(tmp_path / "r")],
                            env={**env, "OCR_BACKEND": "compiled"}, capture_output=True,
                            text=True, cwd=tmp_path, timeout=300)
    assert forced.returncode == 2, forced.stdout + forced.stderr
    assert forced.stderr.strip().splitlines()[-1].startswith(
        "ocr: error: the compiled backend was asked for (OCR_BACKEND=compiled) but is unavailable")
