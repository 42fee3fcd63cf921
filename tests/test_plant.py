"""The simulated plant: energy conservation, RK4 order, zero-order hold, saturation, friction,
encoder quantisation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.control import CartesianPID, PIDGains
from ocr.control.base import Controller, ControlSignals, Target
from ocr.kinematics import TaskKinematics
from ocr.robots.dynamics import rk4_step
from ocr.sim import Encoder, Friction, Plant, simulate
from ocr.sim.trajectories import Constant, PaperSine

ARMS = ["paper-arm", "planar-3dof", "kinova"]
ZERO_G = (0.0, 0.0, 0.0)


class Scripted(Controller):
    """Returns a given torque at each sample and records what it was shown."""

    name = "scripted"

    def __init__(self, arm, sample_time: float, torques: np.ndarray) -> None:
        self.n, self.m, self.sample_time = arm.nv, arm.m, sample_time
        self.torques = np.asarray(torques, dtype=float)
        self.reset()

    def reset(self, q=None, v=None) -> None:
        self.k, self.seen, self._signals = 0, [], None

    def step(self, t: float, q: np.ndarray, v: np.ndarray, target: Target) -> np.ndarray:
        self.seen.append((t, q.copy(), v.copy()))
        tau = self.torques[self.k].copy()
        self.k += 1
        zeros_m, zeros_n = np.zeros(self.m), np.zeros(self.n)
        self._signals = ControlSignals(zeros_m, zeros_m, zeros_m, zeros_n, zeros_n, tau,
                                       np.zeros(self.n, dtype=bool), 0.0)
        return tau

    @property
    def signals(self) -> ControlSignals:
        return self._signals


class RecordingPlant(Plant):
    """A plant that remembers every torque it was asked to apply."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.applied: list[np.ndarray] = []

    def step(self, q, v, tau, dt):
        self.applied.append(np.array(tau, dtype=float))
        return super().step(q, v, tau, dt)


def _initial_velocity(arm, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, arm.nv)


@pytest.mark.parametrize("name", ARMS)
def test_energy_conserved_without_gravity_torque_or_friction(name):
    arm = robot(name, gravity=ZERO_G)
    plant = Plant(arm.model, substeps=4)
    q, v = arm.q_home.copy(), _initial_velocity(arm)
    e0 = plant.energy(q, v)
    assert e0 > 0
    drift, tau = 0.0, np.zeros(arm.nv)
    for _ in range(2000):  # 2 s at 1 ms
        q, v = plant.step(q, v, tau, 1e-3)
        drift = max(drift, abs(plant.energy(q, v) - e0) / e0)
    assert drift < 1e-6
    assert np.linalg.norm(v) > 0.1  # it really moved


@pytest.mark.parametrize("name", ARMS)
def test_rk4_converges_at_fourth_order(name):
    arm = robot(name)
    model, data = arm.model, arm.model.createData()
    rng = np.random.default_rng(1)
    q0, v0 = arm.q_home, rng.uniform(-1.0, 1.0, arm.nv)
    tau = rng.uniform(-0.2, 0.2, arm.nv)
    horizon = 0.2
    q_ref, v_ref = rk4_step(model, data, q0, v0, tau, horizon, 1024)

    def error(steps: int) -> float:
        q, v = rk4_step(model, data, q0, v0, tau, horizon, steps)
        return float(np.linalg.norm(np.r_[pin.difference(model, q_ref, q), v - v_ref]))

    coarse, fine = error(16), error(32)
    order = np.log2(coarse / fine)
    assert 3.5 < order < 4.5, (coarse, fine, order)


@pytest.mark.parametrize("name", ["paper-arm", "kinova"])
def test_zero_order_hold_matches_manual_rk4(name):
    arm = robot(name)
    dt, duration, substeps = 2e-3, 0.1, 3
    steps = int(round(duration / dt)) + 1
    torques = np.random.default_rng(2).uniform(-0.5, 0.5, (steps, arm.nv))
    controller = Scripted(arm, dt, torques)
    plant = Plant(arm.model, substeps=substeps)
    kin = TaskKinematics(arm)
    result = simulate(plant, controller, Constant(kin.position(arm.q_home)), duration, arm.q_home,
                      task_position=kin.position)
    assert result.status == "completed" and result.q.shape == (steps, arm.nq)
    np.testing.assert_array_equal(result.tau, torques)
    data = arm.model.createData()
    q, v = arm.q_home.copy(), np.zeros(arm.nv)
    for k in range(steps):
        np.testing.assert_allclose(result.q[k], q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.v[k], v, rtol=0, atol=1e-12)
        q, v = rk4_step(arm.model, data, q, v, torques[k], dt, substeps)
    # Holding each torque is not the same as holding the mean: the log must see the difference.
    q_mean, _ = rk4_step(arm.model, data, arm.q_home, np.zeros(arm.nv), torques[:-1].mean(0),
                         duration, (steps - 1) * substeps)
    assert np.linalg.norm(pin.difference(arm.model, q_mean, result.q[-1])) > 1e-6


def test_torque_saturation_respected():
    arm = robot("paper-arm")
    gains = PIDGains.create(arm.m, kp=1e6, kd=1e3, ki=0.0)
    controller = CartesianPID(arm, gains, sample_time=1e-3, torque_limit=0.5)
    plant = RecordingPlant(arm.model)
    result = simulate(plant, controller, PaperSine(), 0.3, arm.q_home,
                      task_position=TaskKinematics(arm).position)
    applied = np.array(plant.applied)
    assert applied.shape == (len(result.t) - 1, arm.nv)
    assert np.max(np.abs(applied)) <= 0.5 and np.max(np.abs(result.tau)) <= 0.5
    assert result.saturated.any() and np.isclose(np.max(np.abs(applied)), 0.5)
    assert np.max(np.abs(result.tau_task)) > 0.5  # the unsaturated demand did exceed the bound


@pytest.mark.parametrize("name", ["planar-3dof", "kinova"])
def test_viscous_friction_dissipates_energy(name):
    arm = robot(name, gravity=ZERO_G)
    plant = Plant(arm.model, friction=Friction(viscous=0.02))
    q, v = arm.q_home.copy(), _initial_velocity(arm, seed=3)
    energies = [plant.energy(q, v)]
    for _ in range(1000):
        q, v = plant.step(q, v, np.zeros(arm.nv), 1e-3)
        energies.append(plant.energy(q, v))
    energies = np.array(energies)
    assert np.all(np.diff(energies) < 0)
    assert energies[-1] < 0.99 * energies[0]
    coulomb = Plant(arm.model, friction=Friction(coulomb=0.01))
    q, v = arm.q_home.copy(), _initial_velocity(arm, seed=3)
    for _ in range(200):
        q, v = coulomb.step(q, v, np.zeros(arm.nv), 1e-3)
    assert coulomb.energy(q, v) < energies[0]


@pytest.mark.parametrize("name", ["paper-arm", "kinova"])
def test_encoder_quantisation(name):
    arm = robot(name)
    counts, dt = 2000, 1e-3
    steps = 201
    controller = Scripted(arm, dt, np.zeros((steps, arm.nv)))
    kin = TaskKinematics(arm)
    result = simulate(Plant(arm.model), controller, Constant(kin.position(arm.q_home)), 0.2,
                      arm.q_home, task_position=kin.position, encoder=Encoder(counts))
    neutral = pin.neutral(arm.model)
    quantum = 2 * np.pi / counts
    moved = 0.0
    for k, (_, q_meas, v_meas) in enumerate(controller.seen):
        counts_seen = pin.difference(arm.model, neutral, q_meas) / quantum
        np.testing.assert_allclose(counts_seen, np.round(counts_seen), rtol=0, atol=1e-6)
        error = pin.difference(arm.model, result.q[k], q_meas)
        assert np.max(np.abs(error)) <= quantum / 2 + 1e-9
        np.testing.assert_array_equal(v_meas, result.v[k])  # velocity measured exactly
        moved = max(moved, np.max(np.abs(pin.difference(arm.model, arm.q_home, result.q[k]))))
    assert moved > 10 * quantum  # the arm fell under gravity, so many counts were crossed


def test_joint_limit_stops_hold_a_falling_arm():
    """Paper arm released horizontally, no torque: without stops joint 1 swings through its
    ±π limits; with them it never passes a limit by more than a few degrees."""
    from ocr.sim import JointLimits

    model = pin.Model(robot("paper-arm").model)
    model.lowerPositionLimit = np.array([-0.5, -0.5])
    model.upperPositionLimit = np.array([0.5, 0.5])
    q0, v0 = np.array([0.0, 0.0]), np.zeros(2)

    def worst(plant):
        q, v, low = q0.copy(), v0.copy(), 0.0
        for _ in range(2000):
            q, v = plant.step(q, v, np.zeros(2), 1e-3)
            low = min(low, float(q.min()))
        return low

    assert worst(Plant(model)) < -1.0  # falls through the stop
    held = worst(Plant(model, joint_limits=JointLimits(stiffness=2000.0, damping=20.0)))
    assert -0.5 - np.radians(5.0) < held < -0.45


@pytest.mark.parametrize("kwargs", [{"position_noise": -1.0}, {"velocity_noise": float("nan")},
                                    {"counts_per_rev": -5}])
def test_bad_encoder_settings_are_refused(kwargs):
    from ocr.exceptions import ConfigError

    with pytest.raises(ConfigError, match="encoder"):
        Encoder(**kwargs)


def test_bad_simulate_options_are_refused():
    from ocr.exceptions import ConfigError

    arm = robot("paper-arm")
    ctrl = CartesianPID(arm, PIDGains.create(2, 600, 90))
    kin = TaskKinematics(arm)

    def hold(t):
        return Target(kin.position(arm.q_home), np.zeros(2))

    with pytest.raises(ConfigError, match="on_divergence"):
        simulate(Plant(arm.model), ctrl, hold, 0.1, arm.q_home, task_position=kin.position,
                 on_divergence="ignore")
    with pytest.raises(ConfigError, match="duration"):
        simulate(Plant(arm.model), ctrl, hold, float("nan"), arm.q_home,
                 task_position=kin.position)


def test_both_plants_satisfy_the_plant_protocol():
    """simulate() takes a SimulatedPlant: the Pinocchio plant and the MuJoCo plant are both."""
    from ocr.sim import SimulatedPlant

    arm = robot("paper-arm")
    assert isinstance(Plant(arm.model), SimulatedPlant)
    try:
        from ocr.sim.mujoco_plant import MujocoPlant
    except ImportError:  # pragma: no cover - mujoco is a dev dependency
        pytest.fail("mujoco is part of the dev install")
    assert isinstance(MujocoPlant(arm), SimulatedPlant)
    assert not isinstance(object(), SimulatedPlant)


def test_friction_effort_share_caps_each_joint_at_its_share_of_the_effort():
    """A weak joint's friction is capped at effort_share of its effort (random-44's 0.007 N m
    wrist would otherwise get 0.02 N m, three times its limit); strong joints keep the level."""
    from ocr.exceptions import ConfigError
    from ocr.experiments.factory import make_plant

    arm = robot("random-44")
    effort = np.asarray(arm.effort_limit, dtype=float)
    plant = make_plant(arm, {"friction": {"viscous": 0.01, "coulomb": 0.02,
                                          "effort_share": 0.02}})
    coulomb = np.asarray(plant.friction.coulomb)
    np.testing.assert_allclose(coulomb, np.minimum(0.02, 0.02 * effort))
    np.testing.assert_allclose(plant.friction.viscous, np.minimum(0.01, 0.02 * effort))
    assert coulomb[-1] < 0.02 and coulomb[0] == 0.02
    same = make_plant(arm, {"friction": {"viscous": 0.01, "coulomb": 0.02}})
    assert same.friction.coulomb == 0.02  # without the share: unchanged
    with pytest.raises(ConfigError):
        Friction(coulomb=0.02, effort_share=-1.0)
