"""The guard's re-arm (issue 18, docs/method.md "The guard"): a hand-back is kept while it helps.
When, GUARD_REARM windows after the trip, the cost is still above the tripping window's, the
PID it handed to is losing the path as well, and the optimiser takes the loop again."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ocr.control.constants import GUARD_GROWTH, GUARD_REARM, GUARD_RETRIP
from ocr.control.updates import (
    GUARD_OFF,
    GUARD_TRIPPED,
    GaussNewtonGains,
    guard_step,
    handback_step,
    rearmed_level,
    tripped_guard,
)
from ocr.exceptions import GainError
from ocr.experiments.config import parse_config, tomllib
from ocr.experiments.presets import default_config
from ocr.experiments.runner import run_experiment
from ocr.experiments.toml_writer import dumps_toml

WINDOW = 4


def _after_trip(guard, costs):
    """A tripped ``guard`` fed window means ``costs``: the window it re-arms at, or None, and
    the last state."""
    for i, c in enumerate(costs):
        for _ in range(WINDOW):
            guard, rearm = handback_step(guard, c, WINDOW)
            if rearm:
                return i, guard
    return None, guard


def _trip(level):
    """A guard that has just tripped on a window whose mean is ``level``."""
    guard, k = GUARD_OFF, 0
    for c in [5e-3, 1e-6, 1e-5, 1e-4, level]:  # a start transient, then three rises past it
        for _ in range(WINDOW):
            guard = guard_step(guard, c, k, WINDOW)
            k += 1
    assert guard[-1] and guard[1] == pytest.approx(level)
    return tripped_guard(guard)


def test_the_hand_back_is_kept_while_it_brings_the_cost_down():
    tripped = _trip(1e-2)
    assert tripped == (1.0, pytest.approx(1e-2), 0.0, 0, 0.0, 0.0, 0.0, 0, True)
    assert _after_trip(tripped, [5e-3] * 40)[0] is None  # below the trip: the PID helps
    assert _after_trip(tripped, [2e-2] * 2 + [5e-3] * 40)[0] is None  # a transient, then down


def test_the_optimiser_takes_the_loop_again_when_the_pid_loses_it_too():
    tripped = _trip(1e-2)
    at, guard = _after_trip(tripped, [5e-3] * 2 + [3e-2] * 40)
    assert at == GUARD_REARM - 1  # the first window at which the rule may act
    assert guard == (0.0, pytest.approx(3e-2), pytest.approx(-3e-2), 0, 0.0, 0.0, 0.0, 0,
                     False)  # on probation
    assert rearmed_level(guard) == pytest.approx(3e-2)
    at, _ = _after_trip(tripped, [5e-3] * 8 + [3e-2] * 40)
    assert at == 8  # later: as soon as a window is above the trip's again
    # watching again: three rises, or a window past GUARD_RETRIP times the re-arming level
    k, trips = 0, []
    for c in [3e-2, 1e-2, 2.5e-2, 6e-2, 1.3e-1]:
        for _ in range(WINDOW):
            guard = guard_step(guard, c, k, WINDOW)
            k += 1
        trips.append(guard[-1])
    assert trips == [False, False, False, False, True]


def _windows(guard, costs, k=0):
    """``guard`` fed window means ``costs``: whether it had tripped after each window."""
    trips = []
    for c in costs:
        for _ in range(WINDOW):
            guard = guard_step(guard, c, k, WINDOW)
            k += 1
        trips.append(guard[-1])
    return trips


def test_a_re_armed_optimiser_is_handed_back_when_its_cost_creeps_past_the_level():
    """random-33's pattern: after the re-arm the cost grows 1.5x per window, never a rise, and
    reaches 9x; on probation the guard trips at the first window past GUARD_RETRIP x the
    re-arming level, where a guard that never tripped keeps watching."""
    assert 1.5 < GUARD_GROWTH
    creep = [3e-2 * 1.5**i for i in range(1, 7)]  # 4.5e-2, 6.75e-2, ...
    _, rearmed = _after_trip(_trip(1e-2), [5e-3] * 2 + [3e-2] * 40)
    first = next(i for i, c in enumerate(creep) if c > GUARD_RETRIP * 3e-2)
    trips = _windows(rearmed, creep)
    assert trips.index(True) == first == 1
    fresh = _windows((0.0, 3e-2, 3e-2, 0, 0.0, 0.0, 0.0, 0, False), creep)
    assert not any(fresh)
    # tripped again, it is a hand-back like the first one (and may re-arm again later)
    guard = rearmed
    for i, c in enumerate(creep[:first + 1]):
        for j in range(WINDOW):
            guard = guard_step(guard, c, i * WINDOW + j, WINDOW)
    again = tripped_guard(guard)
    assert again[-1] and again[1] == pytest.approx(creep[first])
    assert _after_trip(again, [creep[first] * 1.1] * 40)[0] == GUARD_REARM - 1


def test_a_guard_that_never_tripped_has_no_probation():
    assert rearmed_level(GUARD_OFF) is None
    assert rearmed_level(_trip(1e-2)) is None


def test_a_window_with_a_saturated_sample_does_not_count():
    """A saturated PID has no torque the optimiser could add, and S, restarted from zero, stays
    at rounding level on joints held at their bounds."""
    tripped = _trip(1e-2)
    guard, at = tripped, None
    for i in range(3 * GUARD_REARM):
        for k in range(WINDOW):
            guard, rearm = handback_step(guard, 3e-2, WINDOW, saturated=(k == 1 and i < 9))
            if rearm:
                at = i
                break
        if at is not None:
            break
    assert at == 9  # the first unsaturated window


def test_a_trip_on_non_finite_values_is_never_re_armed():
    assert _after_trip(GUARD_TRIPPED, [1e300] * 40)[0] is None


def test_the_re_arm_setting_is_validated():
    assert GaussNewtonGains.create().rearm
    assert not GaussNewtonGains.create(rearm=False).rearm
    with pytest.raises(GainError, match="guard_rearm"):
        GaussNewtonGains.create(rearm="no")


def _against_for_good(arm, tables):
    """4 s of ``arm`` with pid, pid+g+oc and pid+g+oc handed back for good ("for-good"), the
    configuration's ``tables`` replaced: the run and the worst-axis second-half RMS [m]."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, controllers=("pid", "pid+g+oc"), duration=4.0)
        data = {**tomllib.loads(config.text), **tables}
        ours = next(c for c in data["controllers"] if c["type"] == "pid+g+oc")
        data["controllers"].append({**ours, "name": "for-good", "guard_rearm": False})
        run = run_experiment(parse_config(dumps_toml(data), source=arm), on_divergence="stop")
    return run, {name: s.worst_rms_second_half for name, s in run.summaries.items()}


RANDOM_311 = {"type": "circle", "center": [0.4367065433513422, 0.11151439178365022,
                                           0.4642809761249505],
              "radius": 0.1039, "plane": [0, 2], "omega": 1.0}
"""random-311's default circle (seeds 300-399 of the family, docs/comparison.md), pinned: its
x-axis task inertia grows 19x along it and the fixed-gain PID with gravity loses it."""


def test_random_311_re_armed_beats_the_pid_that_the_hand_back_alone_loses_to():
    """Nominal plant, 4 s: the guard trips at 1.3 s as the PID's bandwidth falls with the task
    inertia; handed back for good, pid+g+oc ends with that PID (25.3 mm against pid's 12: worse
    than pid); re-armed at 1.8 s, it tracks again (2.61 mm)."""
    run, rms = _against_for_good("random-311", {"trajectory": RANDOM_311})
    meta = run.results["pid+g+oc"].meta
    assert 1.0 < meta["guard_tripped_at"] < 1.6, meta
    assert meta["guard_tripped_at"] + 0.1 * GUARD_REARM <= meta["guard_rearmed_at"] < 2.3, meta
    assert run.results["for-good"].meta["guard_tripped_at"] == meta["guard_tripped_at"]
    assert "guard_rearmed_at" not in run.results["for-good"].meta
    assert [what for _, what in meta["guard_events"]] == ["tripped", "re-armed"]
    assert rms["pid+g+oc"] * 2 < rms["pid"] < rms["for-good"], rms
    assert np.isfinite(run.results["pid+g+oc"].tau).all()


RANDOM_33 = {"type": "circle", "center": [0.12761836716305697, 0.2176683590974716,
                                          0.46268371843779055],
             "radius": 0.1007, "plane": [0, 2], "omega": 1.0}
"""random-33's default circle (the development seeds of the family), pinned."""
REALISTIC_1F = {"substeps": 2,
                "mismatch": {"mass": 0.2, "inertia": 0.2, "seed": 1},
                "friction": {"viscous": 0.01, "coulomb": 0.02, "effort_share": 0.02},
                "encoder": {"counts_per_rev": 318000, "velocity_from_positions": True}}
"""The family contest's realistic plant (scripts/family_contest.py, ``realistic-1f``)."""


def test_random_33_re_armed_on_probation_is_handed_back_before_it_runs_away():
    """Realistic plant, 4 s: the guard trips at 0.9 s and re-arms at 1.4 s; without the
    probation the re-armed cost crept up 9x in 0.75 s (66 mm, pid 84, handed back for good
    21.9); on probation it is handed back again at about twice the re-arming level."""
    run, rms = _against_for_good("random-33", {"trajectory": RANDOM_33, "plant": REALISTIC_1F})
    meta = run.results["pid+g+oc"].meta
    assert "guard_rearmed_at" in meta, meta
    events = meta["guard_events"]  # the first trip, the re-arm, the trip on probation
    assert [what for _, what in events] == ["tripped", "re-armed", "tripped"], events
    assert events[0][0] == meta["guard_tripped_at"] and events[1][0] == meta["guard_rearmed_at"]
    assert events[1][0] < events[2][0] < events[1][0] + 0.6, events
    assert rms["pid+g+oc"] < 1.5 * rms["for-good"], rms
    assert rms["pid+g+oc"] < 0.5 * rms["pid"], rms
