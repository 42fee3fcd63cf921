"""Baseline controllers (IK + joint PD, operational-space control) and, for completeness, the
paper's PID variants, tracking a small circle on the paper arm and on Panda."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.control import CartesianPID, OnlineOptimalController, OptimalGains, PIDGains, Target
from ocr.control.baselines import (
    DifferentialIKPD,
    IKPDGains,
    OperationalSpaceController,
    OSCGains,
)
from ocr.control.registry import CONTROLLERS, BuildContext
from ocr.exceptions import GainError
from ocr.kinematics import TaskKinematics
from ocr.sim import Plant, simulate

RADIUS = 0.03  # [m]
OMEGA = np.pi  # [rad/s]: one turn in 2 s, peak speed 9.4 cm/s
# robot: (duration [s], the two task indices spanning the circle's plane)
SETUPS = {"paper-arm": (2.0, (0, 1)), "panda": (1.5, (0, 2))}

# Final-half RMS bounds [m]. 5 mm is a sixth of the radius and half the static gravity sag
# of the paper's own PID gains (600 N/m: ~10 mm), so a controller that sags does not pass; the
# tuned controllers below reach 0.01-1 mm. On Panda the model-free Cartesian PID (and pid+oc,
# whose sensitivities grow along the undamped null-space motion) leave gravity (22 N m on joint
# 4) and self-motion unbalanced: they stay bounded (14-16 mm with these gains) but do not track,
# which the 25 mm bound records without claiming accuracy.
TRACKING = 5e-3
MODEL_FREE_ON_PANDA = 25e-3


def circle(center: np.ndarray, plane: tuple[int, int]):
    """A circle of RADIUS starting at ``center`` (a point on it), with velocity and accel."""
    a, b = plane

    def target(t: float) -> Target:
        c, s = np.cos(OMEGA * t), np.sin(OMEGA * t)
        x, xd, xdd = center.copy(), np.zeros_like(center), np.zeros_like(center)
        x[a] += RADIUS * (c - 1.0)
        x[b] += RADIUS * s
        xd[a], xd[b] = -RADIUS * OMEGA * s, RADIUS * OMEGA * c
        xdd[a], xdd[b] = -RADIUS * OMEGA**2 * c, -RADIUS * OMEGA**2 * s
        return Target(x, xd, xdd)

    return target


def make_controller(kind: str, arm):
    m, n = arm.m, arm.nv
    panda = arm.name == "panda"
    if kind == "pid":
        gains = PIDGains.create(m, 5000.0, 200.0) if panda else PIDGains.create(m, 2000, 60, 5000)
        return CartesianPID(arm, gains)
    if kind == "pid+g":
        kp, kd = (2000.0, 100.0) if panda else (600.0, 90.0)
        return CartesianPID(arm, PIDGains.create(m, kp, kd), gravity_compensation=True)
    if kind == "pid+oc":
        if panda:
            return OnlineOptimalController(arm, PIDGains.create(m, 5000.0, 200.0),
                                           OptimalGains.create(m, n, 1.0, 5.0, 0.3))
        return OnlineOptimalController(arm, PIDGains.create(m, 600.0, 90.0),
                                       OptimalGains.create(m, n, 17.0, 17.0, 30.0))
    if kind == "pid+g+oc":  # the scale-free optimal part, with the registry's defaults
        return CONTROLLERS[kind].build(arm, {})
    if kind == "ik+pd":  # the baselines with the defaults users run (the registry's)
        return DifferentialIKPD(arm, IKPDGains.from_bandwidth(arm))
    return OperationalSpaceController(arm, OSCGains.from_bandwidth(arm))


def run(arm, controller, duration, target, q0=None):
    kin = TaskKinematics(arm)
    return simulate(Plant(arm.model, substeps=2), controller, target, duration,
                    arm.q_home if q0 is None else q0, task_position=kin.position)


@pytest.mark.parametrize("name", sorted(SETUPS))
@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_tracks_a_small_circle(kind, name):
    arm = robot(name)
    duration, plane = SETUPS[name]
    controller = make_controller(kind, arm)
    assert controller.name == kind
    x0 = TaskKinematics(arm).position(arm.q_home)
    result = run(arm, controller, duration, circle(x0, plane))
    assert result.status == "completed"
    err = np.linalg.norm(result.true_error, axis=1)
    rms = float(np.sqrt(np.mean(err[err.size // 2:] ** 2)))
    bound = MODEL_FREE_ON_PANDA if name == "panda" and kind in ("pid", "pid+oc") else TRACKING
    assert rms < bound, f"{kind} on {name}: final-half RMS error {rms * 1e3:.2f} mm"
    assert np.all(np.abs(result.tau) <= controller.tau_max + 1e-12)
    if kind in ("ik+pd", "osc"):
        np.testing.assert_array_equal(result.tau_o, 0.0)
        np.testing.assert_array_equal(result.cost, 0.0)
        unsat = ~result.saturated
        np.testing.assert_allclose(result.tau[unsat], result.tau_task[unsat])


def test_registry_names_match_the_controllers():
    arm = robot("paper-arm")
    assert {make_controller(kind, arm).name for kind in CONTROLLERS} == set(CONTROLLERS)
    assert all(isinstance(c.description, str) and c.description for c in CONTROLLERS.values())


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_registry_builds_each_type_with_its_defaults_and_records_them(kind):
    """The registry's build equals the hand-built baseline with the same defaults, and its
    effective table re-builds the same controller (every key has a value)."""
    arm = robot("planar-3dof")
    ctype = CONTROLLERS[kind]
    table = ctype.effective(arm, {})
    assert set(table) <= set(ctype.key_names) and table
    built = ctype.build(arm, {"name": "mine"}, BuildContext(sample_time=2e-3))
    again = ctype.build(arm, table, BuildContext(sample_time=2e-3))
    assert built.name == "mine" and again.name == kind and built.sample_time == 2e-3
    for attr in ("gains", "optimal", "joint_damping"):
        if hasattr(built, attr):
            a, b = getattr(built, attr), getattr(again, attr)
            for field in getattr(a, "__dataclass_fields__", {None: None}):
                x = a if field is None else getattr(a, field)
                y = b if field is None else getattr(b, field)
                np.testing.assert_array_equal(x, y)


def test_registry_refuses_a_key_of_another_type():
    from ocr.exceptions import ConfigError

    with pytest.raises(ConfigError, match="ik_gain.*did you mean|takes no key 'ik_gain'"):
        CONTROLLERS["pid"].build(robot("paper-arm"), {"ik_gain": 3.0})


@pytest.mark.parametrize(
    "build",
    [
        lambda a: IKPDGains.create(a.m, a.nv, kp=[1.0] * (a.nv + 1), kd=1.0),
        lambda a: IKPDGains.create(a.m, a.nv, kp=-1.0, kd=1.0),
        lambda a: IKPDGains.create(a.m, a.nv, kp=1.0, kd=-0.1),
        lambda a: IKPDGains.create(a.m, a.nv, kp=1.0, kd=1.0, ik_gain=0.0),
        lambda a: IKPDGains.create(a.m, a.nv, kp=1.0, kd=1.0, damping=-0.01),
        lambda a: IKPDGains.create(a.m, a.nv, kp=1.0, kd=1.0, null_gain=[1.0, np.nan]),
        lambda a: OSCGains.create(a.m, a.nv, kp=[100.0] * (a.m + 1)),
        lambda a: OSCGains.create(a.m, a.nv, kp=-100.0),
        lambda a: OSCGains.create(a.m, a.nv, kd=-1.0),
        lambda a: OSCGains.create(a.m, a.nv, null_kd=-1.0),
        lambda a: OSCGains.create(a.m, a.nv, regularisation=0.0),
        lambda a: IKPDGains.from_bandwidth(a, bandwidth=-1.0),
        lambda a: OSCGains.from_bandwidth(a, null_bandwidth=-1.0),
        # gains sized for another arm, given to the controller
        lambda a: DifferentialIKPD(a, IKPDGains.create(a.m, a.nv + 1, kp=1.0, kd=1.0)),
        lambda a: OperationalSpaceController(a, OSCGains.create(a.m + 1, a.nv)),
        lambda a: OperationalSpaceController(a, OSCGains.create(a.m, a.nv), torque_limit=-1.0),
        lambda a: DifferentialIKPD(a, IKPDGains.from_bandwidth(a), sample_time=0.0),
        lambda a: OperationalSpaceController(a, OSCGains.create(a.m, a.nv), q_home=[0.0]),
    ],
)
def test_bad_gains_raise_at_construction(build):
    with pytest.raises(GainError):
        build(robot("paper-arm"))


def test_osc_is_finite_at_a_singular_configuration():
    """Fully stretched (q = 0: J's radial row vanishes), target 10 cm beyond reach."""
    arm = robot("paper-arm")
    controller = OperationalSpaceController(arm, OSCGains.from_bandwidth(arm, bandwidth=20.0))
    goal = np.array([0.405, 0.0])
    result = run(arm, controller, 0.5, lambda t: Target(goal, np.zeros(2)), q0=np.zeros(2))
    assert result.status == "completed"
    assert np.all(np.isfinite(result.tau_task)) and np.all(np.isfinite(result.q))
    # Unsaturated demand stays within a few times the 3.5 N m bound (an unregularised Λ
    # demands thousands of N m here and flips the arm over).
    assert np.abs(result.tau_task).max() < 20.0
    # The arm stays stretched toward the goal and holds the reachable (vertical) axis.
    assert np.all(result.x[:, 0] > 0.29)
    assert np.abs(result.x[:, 1]).max() < 5e-3


def test_osc_produces_the_commanded_task_acceleration(rng):
    """Without saturation, J q̈ + J̇ q̇ = ẍ_d + K_d ė + K_p e, and the null-space posture torque
    adds no task acceleration (J̄ is dynamically consistent)."""
    arm = robot("panda")
    gains = OSCGains.from_bandwidth(arm, bandwidth=15.0, null_bandwidth=8.0,
                                    regularisation=1e-9)
    controller = OperationalSpaceController(arm, gains, torque_limit=np.inf)
    kin, data = TaskKinematics(arm), arm.model.createData()
    for _ in range(3):
        q = arm.random_configuration(rng, 0.5)
        v = rng.standard_normal(arm.nv)
        target = Target(kin.position(q) + rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3),
                        rng.normal(0, 1.0, 3))
        tau = controller.step(0.0, q, v, target)
        state = kin.compute(q, v)
        acc = state.J @ pin.aba(arm.model, data, q, v, tau) + state.N @ v
        wanted = (target.xdd + gains.kd * (target.xd - state.xdot)
                  + gains.kp * (target.x - state.x))
        np.testing.assert_allclose(acc, wanted, atol=1e-6 * (1 + np.abs(wanted).max()))
        assert np.abs(controller.signals.tau_task - tau).max() == 0.0


def test_ik_reference_tracks_the_cartesian_target():
    """x(q_r) follows x_d (CLIK error dynamics ė = -K_ik e) while the arm follows q_r."""
    arm = robot("panda")
    duration, plane = SETUPS["panda"]
    controller = DifferentialIKPD(arm, IKPDGains.from_bandwidth(arm, bandwidth=30.0))
    kin, plant = TaskKinematics(arm), Plant(arm.model, substeps=2)
    target = circle(kin.position(arm.q_home), plane)
    q, v = arm.q_home.copy(), np.zeros(arm.nv)
    controller.reset(q, v)
    assert controller.q_ref is not None and np.array_equal(controller.q_ref, q)
    ref_err, joint_err = [], []
    dt = controller.sample_time
    for k in range(int(round(duration / dt))):
        goal = target(k * dt)
        tau = controller.step(k * dt, q, v, goal)
        ref_err.append(np.linalg.norm(kin.position(controller.q_ref) - goal.x))
        joint_err.append(np.linalg.norm(arm.difference(q, controller.q_ref)))
        q, v = plant.step(q, v, tau, dt)
    # Observed ~1e-5 m: the Euler step of the reference at 1 kHz; 0.2 mm leaves a margin.
    assert max(ref_err) < 2e-4
    assert max(joint_err) < 0.02
    assert controller.qd_ref.shape == (arm.nv,)


def test_ik_reference_velocity_solves_the_clik_equation(rng):
    """With λ = 0, J q̇_r equals ẋ_d + K_ik (x_d - x(q_r)) exactly, whatever the null term."""
    arm = robot("panda")
    gains = IKPDGains.create(arm.m, arm.nv, kp=1.0, kd=1.0, ik_gain=[5.0, 10.0, 20.0],
                             damping=0.0, null_gain=3.0)
    controller = DifferentialIKPD(arm, gains)
    kin = TaskKinematics(arm)
    q_r = arm.random_configuration(rng, 0.5)
    target = Target(kin.position(q_r) + rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3))
    qd = controller.reference_velocity(q_r, target)
    expected = target.xd + gains.ik_gain * (target.x - kin.position(q_r))
    np.testing.assert_allclose(kin.jacobian(q_r) @ qd, expected, atol=1e-10)
    # The posture term is active (q_r is away from home) and lives in the null space.
    no_null = DifferentialIKPD(arm, gains.__class__(gains.ik_gain, 0.0, gains.kp, gains.kd,
                                                    np.zeros(arm.nv)))
    assert np.linalg.norm(qd - no_null.reference_velocity(q_r, target)) > 1e-3
