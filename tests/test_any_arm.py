"""Any arm a user brings (issue 18): on a seeded sample of the random-arm family and on
example-robot-data arms that are not bundled, `ocr run ARM`'s defaults (the fitted path and
start, every controller's arm-scaled gains) give `pid+g+oc` the issue's targets: completed, at
least 10x below the PID's worst-axis second-half RMS, below pid+g's, no joint past its limits.

The whole family is measured by scripts/family_contest.py (docs/comparison.md); these runs are
short (3 s) so the suite stays fast, and each sample arm stands for a failure the defaults had:
a weak, light wrist whose null-space damping diverged at 1 kHz (random-1), a long redundant
chain (random-5), a non-redundant arm (random-11), a prismatic-heavy arm (random-38), arms
stretched and singular at q = 0 whose default start is moved (random-17-zero, random-22-zero),
and two arms whose paths, fitted with a 5 % margin to the limits, needed a joint inside the
barrier's 10 % band or at its bound (random-31 lost to the PID; non-redundant random-57 tracked
at 0.06 mm with a joint 0.26 rad past its limit): the fit keeps the band's margin since.
random-219 (3 joints, seed 219 of the slice the defaults were judged on) has a PD mode at
2.7/s: at the old fixed 20 ms time constant pid+g+oc was 0.61 mm against pid's 0.33
(ocr.control.loop_modes). random-382 (three near-coplanar prismatic joints) has a diagonal PD
unstable as sampled at 1 ms, so its default is the full matrix (ocr.control.defaults.pd_shape):
with the diagonal one every controller chattered at its bounds, and on the realistic plant
pid+g+oc was worse than the PID.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ocr.control.defaults import NULL_EFFORT_SHARE, NULL_MAX_RATE, default_nullspace_gains
from ocr.control.nullspace import bounded_joints
from ocr.experiments.presets import default_config
from ocr.experiments.runner import run_experiment
from ocr.robots import load_robot
from ocr.sim.feasibility import LIMIT_MARGIN

LIMIT_TOLERANCE = 1e-3  # [rad or m]


def _run(arm: str, duration: float = 3.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, controllers=("pid", "pid+g", "pid+g+oc"),
                                duration=duration)
        return run_experiment(config)


def _excess(run, name: str) -> float:
    iq, _, lo, hi = bounded_joints(run.robot.model)
    q = run.results[name].q[:, iq]
    return float(np.max(np.maximum(lo - q, q - hi), initial=0.0))


SLOW = pytest.mark.slow
FULL = {"random-31": 4.0, "random-57": 4.0, "random-22-zero": 4.0, "random-219": 4.0,
        "random-382": 4.0}
"""Arms run for the family's 4 s: with the old 5 % fit, random-31's guard tripped at 3.1 s and
random-57's joint passed its limit after 3 s, so a 3 s run would pass either way; random-22-zero
passed at 3 s and not at 4 (0.93 mm against pid 2.94) until the fit checked the route that holds
the start posture (ocr.sim.route)."""


@pytest.mark.parametrize("arm", [pytest.param("random-1", marks=SLOW),
                                 pytest.param("random-5", marks=SLOW), "random-11",
                                 pytest.param("random-38", marks=SLOW), "random-57",
                                 pytest.param("random-31", marks=SLOW),
                                 pytest.param("random-17-zero", marks=SLOW),
                                 pytest.param("random-22-zero", marks=SLOW), "random-219",
                                 "random-382"])
def test_pid_g_oc_meets_the_targets_on_a_sample_of_random_arms(arm):
    run = _run(arm, FULL.get(arm, 3.0))
    s = run.summaries
    assert all(x.completed for x in s.values()), {k: x.status for k, x in s.items()}
    ours, pid, gravity = (s[c].worst_rms_second_half for c in ("pid+g+oc", "pid", "pid+g"))
    assert ours * 10 <= pid, f"{arm}: pid+g+oc {ours:.3g} m against pid {pid:.3g} m"
    assert ours <= gravity, f"{arm}: pid+g+oc {ours:.3g} m against pid+g {gravity:.3g} m"
    assert _excess(run, "pid+g+oc") <= LIMIT_TOLERANCE


REALISTIC_1F = {"mismatch": {"mass": 0.2, "inertia": 0.2, "seed": 1},
                "friction": {"viscous": 0.01, "coulomb": 0.02, "effort_share": 0.02},
                "encoder": {"counts_per_rev": 318000, "velocity_from_positions": True}}
"""The family contest's ``realistic-1f`` plant (scripts/contest.py)."""


@pytest.mark.parametrize("shape", ["auto", "diagonal"])
def test_random_382_on_the_realistic_plant_with_the_full_and_the_diagonal_pd(shape):
    """With the default (full-matrix) PD pid+g+oc is at least 5x below the PID (9.4x measured)
    and below pid+g; with the diagonal one, unstable as sampled, it was worse than the PID
    (3.02 mm against 2.3, every controller saturated on 76-87 % of the samples)."""
    import dataclasses

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config("random-382", controllers=("pid", "pid+g", "pid+g+oc"),
                                duration=4.0)
        config = dataclasses.replace(
            config, plant={**config.plant, **REALISTIC_1F},
            controllers=tuple({**c, "pd_shape": shape} for c in config.controllers))
        run = run_experiment(config)
    s = run.summaries
    ours, pid, gravity = (s[c].worst_rms_second_half for c in ("pid+g+oc", "pid", "pid+g"))
    saturated = float(np.mean(run.results["pid"].saturated.any(axis=1)))
    if shape == "auto":
        assert ours * 5 <= pid and ours <= gravity, (ours, pid, gravity)
        assert saturated < 0.1, saturated  # 3.5 % measured (76-87 % with the diagonal PD)
    else:
        assert ours > pid and saturated > 0.5, (ours, pid, saturated)


def test_a_singular_default_start_is_moved_and_said():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config("random-17-zero")
    assert "q0" in config.robot
    assert "moved from q = 0" in config.experiment["start"]


def test_the_null_space_defaults_respect_the_sample_rate_and_the_effort_of_a_weak_wrist():
    """random-1's wrist is 3e4 times lighter than its base and has a 0.046 N m limit: without
    the caps its damping rate was 3600/s (past the 2000/s a 1 kHz damper holds) and its
    posture spring 1.7 N m/rad."""
    from ocr.control.defaults import joint_inertia

    robot = load_robot("random-1")
    gains = default_nullspace_gains(robot)
    own = joint_inertia(robot)
    assert np.all(gains.damping / own <= 2 * NULL_MAX_RATE * (1 + 1e-12))
    assert np.all(gains.stiffness / own <= NULL_MAX_RATE**2 * (1 + 1e-12))
    assert np.all(gains.stiffness <= NULL_EFFORT_SHARE * robot.effort_limit * (1 + 1e-12))
    assert gains.damping[-1] / own[-1] * 1e-3 < 2.0  # the sampled damper is stable


def _erd_urdf(relative: str) -> str:
    from ocr.robots.registry import _erd_paths

    root = _erd_paths("panda")[1][0]
    return f"{root}/example-robot-data/robots/{relative}"


@pytest.mark.slow
def test_an_arm_whose_zero_posture_is_at_its_limits_starts_inside_and_tracks():
    """bravo7_no_ee (example-robot-data, not bundled) has three joints at their lower limit 0
    at q = 0: the default start moves inside, and pid+g+oc beats pid by 10x from there."""
    urdf = _erd_urdf("bravo7_description/urdf/bravo7_no_ee.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(urdf, controllers=("pid", "pid+g+oc"), duration=3.0)
    assert f"within {LIMIT_MARGIN:.0%} of a limit" in config.experiment["start"]
    run = run_experiment(config)
    ours, pid = (run.summaries[c].worst_rms_second_half for c in ("pid+g+oc", "pid"))
    assert run.summaries["pid+g+oc"].completed and ours * 10 <= pid
    assert _excess(run, "pid+g+oc") <= LIMIT_TOLERANCE


@pytest.mark.parametrize("arm", ["random-0", "random-3", "random-19", "random-20", "random-22"])
def test_the_default_path_fits_where_it_was_refused(arm):
    """These arms' default circle was refused: the bounded IK stopped at the miss its own
    centring step had just made (random-0's first sample), or the sampled workspace estimate
    put the home outside it. The fitted path is followed inside the limits with the margin."""
    from ocr.kinematics import TaskKinematics
    from ocr.sim.feasibility import check_feasible
    from ocr.sim.trajectory_spec import make_trajectory

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, duration=8.0)
    robot = load_robot(arm)
    x0 = TaskKinematics(robot).position(robot.q_home)
    path = make_trajectory(config.trajectory, robot.m, x0)
    assert check_feasible(robot, path, 8.0, robot.q_home, margin=LIMIT_MARGIN).feasible


@pytest.mark.slow
def test_baxters_arm_starts_where_it_can_carry_itself_and_tracks():
    """baxter's right arm (example-robot-data, the rest locked) at q = 0 is stretched sideways:
    gravity needs 113 % of right_s1's effort there, and pid+g+oc saturated 63 % of the time. The
    default start moves to a bent posture that needs at most 80 % of each effort."""
    from ocr.sim.posture import GRAVITY_LOAD, gravity_load

    lock = ["head_pan", *(f"left_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")),
            *(f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr")]
    from ocr.robots import RobotRef

    ref = RobotRef.create(_erd_urdf("baxter_description/urdf/baxter.urdf"),
                          frame="right_gripper", lock={j: 0.0 for j in lock})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(ref, controllers=("pid", "pid+g+oc"), duration=4.0)
        assert "gravity needs 113%" in config.experiment["start"]
        run = run_experiment(config)
    assert gravity_load(run.robot, run.q0) <= GRAVITY_LOAD
    ours, pid = (run.summaries[c].worst_rms_second_half for c in ("pid+g+oc", "pid"))
    assert run.summaries["pid+g+oc"].completed and ours * 10 <= pid
    assert _excess(run, "pid+g+oc") <= LIMIT_TOLERANCE


def _tracking(arm: str, metric: str, duration: float = 3.0):
    """pid and pid+g+oc (null-space metric ``metric``) on ``arm``'s default path."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, controllers=("pid", "pid+g+oc"), duration=duration)
        config.controllers[1]["null_metric"] = metric
        run = run_experiment(config)
    return run, *(run.summaries[c].worst_rms_second_half for c in ("pid+g+oc", "pid"))


@pytest.mark.slow
def test_the_inertia_metric_keeps_the_posture_off_the_tool_of_a_light_wrist():
    """random-44's last joint has a 0.007 N m limit and is light: with the kinematic projector
    the posture and barrier torques accelerate the tool, F_o fights them until |Jᵀ F_o| reaches
    the wrist's bound, and the clamp then scales all of F_o down (23 mm at 4 s, 2.7x pid). With
    W = M⁻¹(q_rest) (the default) the same arm tracks at 0.14 mm, inside its limits."""
    run, ours, pid = _tracking("random-44", "inertia")
    assert run.summaries["pid+g+oc"].completed and ours * 10 <= pid
    assert _excess(run, "pid+g+oc") <= LIMIT_TOLERANCE
    _, kinematic, _ = _tracking("random-44", "identity")
    assert kinematic > 5 * ours, f"identity {kinematic:.3g} m, inertia {ours:.3g} m"


@pytest.mark.slow
def test_verify_checks_the_closed_loop_from_the_start_ocr_run_uses(capsys):
    """bravo7_no_ee's home q = 0 has three joints at their lower limit, where `ocr run` never
    starts and where the barrier is flat (held below 1 % of its band): the closed-loop rows
    failed there (S_q off by 8e-2 relative). They now start where `ocr run` does, and say so."""
    from ocr.cli import main

    assert main(["verify", _erd_urdf("bravo7_description/urdf/bravo7_no_ee.urdf"),
                 "--samples", "2"]) == 0
    out = capsys.readouterr().out
    assert "closed-loop check from the start of `ocr run`: moved from q = 0" in out


def test_random_263_zero_on_the_realistic_plant_is_handed_back_by_the_fast_windows(compiled):
    """The family's last run worse than the PID until the guard's fast windows (docs/comparison.md,
    "The guard's window"): the optimiser's task force buckles the light wrist's self-motion at
    2.1 s and the error bursts from 1 to 36 mm in 0.2 s. The long windows (5 T_c) alone trip
    only at 2.40 s, after the peak, and pid+g+oc ended above the PID (7.22 mm against 5.11
    measured); the fast windows (1.5 T_c) trip at 2.23 s (2.55 mm). Both backends trip at the
    same sample (the compiled run's guard is C++, src/native/run.cpp)."""
    import dataclasses

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config("random-263-zero", controllers=("pid", "pid+g+oc"),
                                duration=4.0)
        long_only = {"name": "long", "type": "pid+g+oc", "guard_fast_window": 0.0}
        config = dataclasses.replace(config, plant={**config.plant, **REALISTIC_1F},
                                     controllers=(*config.controllers, long_only))
        runs = {b: run_experiment(config, backend=b) for b in ("compiled", "python")}
    trips = {b: {k: r.results[k].meta.get("guard_tripped_at") for k in ("pid+g+oc", "long")}
             for b, r in runs.items()}
    assert trips["compiled"] == trips["python"], trips
    assert trips["python"]["pid+g+oc"] < 2.3 < trips["python"]["long"], trips
    for run in runs.values():
        s = {k: v.worst_rms_second_half for k, v in run.summaries.items()}
        assert s["pid+g+oc"] < s["pid"] and 2 * s["pid+g+oc"] < s["long"], s
