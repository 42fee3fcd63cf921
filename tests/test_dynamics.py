"""The Pinocchio derivatives the sensitivity ODE rests on, checked on the manifold.

``computeABADerivatives`` gives ∂q̈/∂q, ∂q̈/∂q̇ and M⁻¹ = ∂q̈/∂τ. The sensitivities use them in
tangent coordinates; a convention slip (e.g. for continuous joints, nq ≠ nv) would show here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.checks.finite_diff import fd_derivative


@pytest.mark.parametrize("name", ["paper-arm", "planar-3dof", "panda", "kinova", "ur5"])
def test_aba_derivatives_match_finite_differences(name, rng):
    arm = robot(name)
    model, data = arm.model, arm.model.createData()
    q, v = arm.random_configuration(rng), rng.standard_normal(arm.nv)
    tau = rng.standard_normal(arm.nv)
    pin.computeABADerivatives(model, data, q, v, tau)
    ddq_dq, ddq_dv, minv = data.ddq_dq.copy(), data.ddq_dv.copy(), data.Minv.copy()

    def aba(qq, vv=v, tt=tau):
        return pin.aba(model, model.createData(), qq, vv, tt).copy()

    fd_q = fd_derivative(model, q, aba)
    fd_v = np.column_stack([(aba(q, v + 1e-6 * e) - aba(q, v - 1e-6 * e)) / 2e-6
                            for e in np.eye(arm.nv)])
    fd_tau = np.column_stack([(aba(q, v, tau + 1e-6 * e) - aba(q, v, tau - 1e-6 * e)) / 2e-6
                              for e in np.eye(arm.nv)])
    scale = 1.0 + np.abs(fd_q).max()
    np.testing.assert_allclose(ddq_dq, fd_q, atol=1e-6 * scale)
    np.testing.assert_allclose(ddq_dv, fd_v, atol=1e-6 * (1.0 + np.abs(fd_v).max()))
    np.testing.assert_allclose(minv, fd_tau, atol=1e-6 * (1.0 + np.abs(fd_tau).max()))
    # M⁻¹ comes back full (both triangles) and is the inverse of the symmetrised crba.
    mass = pin.crba(model, model.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    np.testing.assert_allclose(minv, minv.T, atol=1e-12 * np.abs(minv).max())
    np.testing.assert_allclose(minv @ mass, np.eye(arm.nv), atol=1e-9)
