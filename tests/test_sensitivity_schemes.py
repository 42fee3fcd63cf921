"""The cheaper sensitivity schemes (ocr.control.schemes) against their own definitions, on one
period from random states with a random D, on the paper arm, planar-3dof (redundant), panda
(redundant) and kinova (continuous joints, nq != nv):

- "heun" and "euler" equal the central finite difference of the Heun / Euler step map of the
  state (q perturbed with pinocchio.integrate, v and tau directly), as "rk4" equals that of the
  RK4 step map;
- "rk4-frozen" equals the exact flow of the variational equation with A_q, A_v, M^-1 held at
  the sample (the exponential of its block system, the coefficients from central differences
  of ABA);
- each approaches "rk4" with the order its derivation states (docs/method.md).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.checks.schemes import frozen_flow, step_map_sensitivity, verify_scheme
from ocr.control import schemes
from ocr.control.sensitivity import SCHEMES, SensitivityPropagator

ARMS = ["paper-arm", "planar-3dof", "panda", "kinova"]
DT = 1e-3


def _state(arm, seed: int):
    rng = np.random.default_rng(seed)
    n = arm.nv
    q = arm.integrate(arm.q_home, 0.4 * rng.standard_normal(n))
    v = rng.standard_normal(n)
    tau = 0.3 * pin.rnea(arm.model, arm.model.createData(), q, v, np.zeros(n))
    s_q, s_v = 1e-3 * rng.standard_normal((n, n)), 1e-2 * rng.standard_normal((n, n))
    d = np.eye(n) + 0.2 * rng.standard_normal((n, n))
    return q, v, tau, s_q, s_v, d


@pytest.mark.parametrize("substeps", [1, 2])
@pytest.mark.parametrize("name", ARMS)
@pytest.mark.parametrize("scheme", ["heun", "euler"])
def test_a_low_order_scheme_is_the_derivative_of_its_step_map(name, scheme, substeps):
    arm = robot(name)
    q, v, tau, s_q, s_v, d = _state(arm, 3)
    got_q, got_v = SensitivityPropagator(arm.model, scheme, substeps).step(
        q, v, tau, s_q, s_v, d, DT)
    want_q, want_v = step_map_sensitivity(arm.model, scheme, q, v, tau, s_q, s_v, d, DT,
                                          substeps)
    scale = max(np.max(np.abs(want_q)), np.max(np.abs(want_v)))
    assert np.max(np.abs(got_q - want_q)) <= 1e-7 * scale
    assert np.max(np.abs(got_v - want_v)) <= 1e-7 * scale


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("name", ARMS)
def test_the_frozen_scheme_is_the_flow_of_the_equation_frozen_at_the_sample(name, substeps):
    """Against the exponential of the block system, its A_q, A_v, M^-1 by central differences
    of ABA (ocr.checks.schemes.frozen_flow): the one derivative call at the sample is right, and
    RK4 on the frozen equation is its flow to O(h^5)."""
    arm = robot(name)
    q, v, tau, s_q, s_v, d = _state(arm, 5)
    want_q, want_v = frozen_flow(arm.model, q, v, tau, s_q, s_v, d, DT)
    got_q, got_v = SensitivityPropagator(arm.model, "rk4-frozen", substeps).step(
        q, v, tau, s_q, s_v, d, DT)
    scale = max(np.max(np.abs(want_q)), np.max(np.abs(want_v)))
    assert np.max(np.abs(got_q - want_q)) <= 1e-7 * scale
    assert np.max(np.abs(got_v - want_v)) <= 1e-7 * scale


@pytest.mark.parametrize("scheme", ["heun", "rk4-frozen", "euler"])
def test_verify_checks_a_scheme_against_its_definition(scheme):
    rows = verify_scheme(robot("kinova"), scheme, samples=2, closed_loop=False)
    assert len(rows) == 1 and rows[0].ok, rows
    assert scheme in rows[0].quantity


@pytest.mark.parametrize("name", ARMS)
@pytest.mark.parametrize(("scheme", "order"), [("heun", 3), ("rk4-frozen", 2), ("euler", 2)])
def test_a_low_order_scheme_approaches_rk4_with_its_order(name, scheme, order):
    """The one-period difference to "rk4" in S_v shrinks as dt^order (its local error): halving
    dt divides it by about 2^order (within a factor 1.5)."""
    arm = robot(name)
    q, v, tau, s_q, s_v, d = _state(arm, 7)
    errors = []
    for dt in (4e-3, 2e-3):
        ref = SensitivityPropagator(arm.model, "rk4").step(q, v, tau, s_q, s_v, d, dt)[1]
        got = SensitivityPropagator(arm.model, scheme).step(q, v, tau, s_q, s_v, d, dt)[1]
        errors.append(np.max(np.abs(got - ref)))
    ratio = errors[0] / errors[1]
    assert 2 ** order / 1.5 <= ratio <= 2 ** order * 1.5, f"ratio {ratio:.2f}"


def test_the_schemes_are_the_keys_choices():
    from ocr.control.types_optimal import OPTIMAL_KEYS

    key = next(k for k in OPTIMAL_KEYS if k.name == "scheme")
    assert tuple(key.choices) == SCHEMES
    assert set(schemes.LOW_ORDER) <= set(SCHEMES)


def test_ocr_verify_checks_the_scheme_given_or_in_the_file(tmp_path, capsys, monkeypatch):
    from ocr.checks import schemes as checks
    from ocr.cli import main

    assert main(["verify", "planar-3dof", "--samples", "1", "--no-closed-loop",
                 "--scheme", "rk4-frozen"]) == 0
    out = capsys.readouterr().out
    assert "scheme rk4-frozen: one period = the exact flow of the frozen equation" in out
    config = tmp_path / "heun.toml"
    config.write_text('[robot]\nname = "paper-arm"\n[[controllers]]\ntype = "pid+oc"\n'
                      'scheme = "heun"\n[trajectory]\ntype = "hold"\n')
    assert main(["verify", str(config), "--samples", "1", "--no-closed-loop"]) == 0
    assert "scheme heun: one period = d(heun step map)" in capsys.readouterr().out
    # a scheme that disagrees with its definition fails the check
    monkeypatch.setattr(checks, "step_map_sensitivity",
                        lambda *a, **k: tuple(1.01 * x for x in
                                              checks.SensitivityPropagator(a[0], a[1]).step(
                                                  *a[2:9])))
    assert main(["verify", str(config), "--samples", "1", "--no-closed-loop"]) == 1
