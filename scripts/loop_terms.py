"""The stabilising part's instantaneous growth rate along a pid+g+oc run, term by term.

``python scripts/loop_terms.py STUDY.toml CASE PLANT T [T ...]`` runs the case's ``pid+g+oc``
(the study's configuration for that case and plant kind, guard off, Python backend) and, at each
time T [s], linearises the closed loop the controller's own sensitivities integrate,

    M δq̈ = T_q δq + T_v δq̇,   T_q = −Jᵀ(K_p J + K_d N) + ∂g/∂q − ∂g/∂q|plant + T_q,null
                                       + ∂(Jᵀ F)/∂q + ∂(Jᵀ F_o)/∂q,

on the controller's model at the run's state, and prints its largest real eigenvalue part
[1/s] (> 0: a mode that grows) with all terms and with one removed at a time: the null-space
posture and barrier, the geometric stiffness of the PID's force F and of the optimiser's F_o
(H F, H F_o with H = ∂Jᵀ/∂q). random-263-zero (docs/comparison.md) is what it was written for.

``--forces`` also prints, at each T, the self-motion's stiffness: the smallest eigenvalue of
Zᵀ sym(−T_q) Z [N m/rad] (Z an orthonormal basis of the null space of J; < 0: the self-motion
buckles), with all terms and without H F_o; and the task forces [N] the optimiser's F_o stands
against: Λ J M⁻¹ τ (the force that gives the tool the same acceleration, Λ = (J M⁻¹ Jᵀ)⁻¹) of
the joint damping −B q̇ and of the null-space torque τ_n, beside F_o and the PID's F.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np
import pinocchio as pin
import tomllib

os.environ["OCR_BACKEND"] = "python"  # the period's internals are read between samples

from ocr.control.controller_type import BuildContext  # noqa: E402
from ocr.control.gains import gain_rows  # noqa: E402
from ocr.control.pid import pid_force  # noqa: E402
from ocr.control.registry import controller_type  # noqa: E402
from ocr.exceptions import OcrError  # noqa: E402
from ocr.experiments.config import parse_config  # noqa: E402
from ocr.experiments.factory import make_plant  # noqa: E402
from ocr.experiments.runner import build_robot, initial_configuration  # noqa: E402
from ocr.experiments.toml_writer import dumps_toml  # noqa: E402
from ocr.kinematics import TaskKinematics  # noqa: E402
from ocr.sim.trajectory_spec import make_trajectory  # noqa: E402
from ocr.studies import parse_study  # noqa: E402


def _growth(mass_inv: np.ndarray, t_q: np.ndarray, t_v: np.ndarray) -> float:
    n = t_q.shape[0]
    system = np.block([[np.zeros((n, n)), np.eye(n)], [mass_inv @ t_q, mass_inv @ t_v]])
    return float(np.max(np.linalg.eigvals(system).real))


def _self_motion_stiffness(J: np.ndarray, t_q: np.ndarray) -> float:
    """The smallest eigenvalue of Zᵀ sym(−T_q) Z, Z an orthonormal basis of null(J) [N m/rad]
    (infinite when J has no null space)."""
    basis = np.linalg.svd(J)[2][J.shape[0]:].T
    if not basis.size:
        return float("inf")
    return float(np.linalg.eigvalsh(basis.T @ (-0.5 * (t_q + t_q.T)) @ basis).min())


def _vector(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:+.3g}" for v in x) + ")"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study")
    parser.add_argument("case")
    parser.add_argument("plant", help="the plant kind's label (nominal, realistic-1f, ...; "
                        "any word for a study without a plant_kind axis)")
    parser.add_argument("times", nargs="+", type=float, help="sample times [s]")
    parser.add_argument("--joints", action="store_true",
                        help="also each joint's negative stiffness from H F_o (the diagonal of "
                             "H F_o) and its posture spring K_n [N m/rad]")
    parser.add_argument("--forces", action="store_true",
                        help="also the self-motion's stiffness with and without H F_o, and the "
                             "task forces of the joint damping and the null-space torque")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    try:
        with open(args.study, encoding="utf-8") as f:
            study = parse_study(f.read(), source=args.study)
    except (OSError, OcrError) as exc:
        print(f"loop_terms: {exc}", file=sys.stderr)
        return 2
    spec = next((s for s in study.runs() if s.controller == "pid+g+oc"
                 and s.params.get("case") == args.case
                 and s.params.get("plant_kind", args.plant) == args.plant),
                None)
    if spec is None:
        print(f"loop_terms: no pid+g+oc run of {args.case} on {args.plant} in {args.study}",
              file=sys.stderr)
        return 2
    data = tomllib.loads(spec.config_text)
    data["controllers"] = [{"type": "pid+g+oc", "name": "pid+g+oc", "guard": False}]
    config = parse_config(dumps_toml(data), source=args.case)
    robot = build_robot(config)
    q0 = initial_configuration(robot, config.robot)
    plant = make_plant(robot, config.plant, "python")
    ctrl = controller_type("pid+g+oc").build(
        robot, config.controllers[0], BuildContext(1e-3, q0=q0, backend="python"))
    trajectory = make_trajectory(config.trajectory, robot.m, TaskKinematics(robot).position(q0))
    p, work, n, dt = ctrl.params, ctrl.workspace, robot.nv, 1e-3
    plant_data = plant.model.createData()
    q, v = q0.copy(), np.zeros(n)
    ctrl.reset(q, v)
    marks = {int(round(t / dt)) for t in args.times}
    print("t [s]  |F_o| [N]  all  no-null  no-H·F_o  no-H·F   (largest Re λ [1/s])")
    for k in range(max(marks) + 1):
        t = k * dt
        if k in marks:
            ks = work.task.evaluate(q, v, trajectory(t))
            g, decision = p.pid, ctrl.state.decision
            force = pid_force(g, ks.e, ks.edot, ctrl.state.z)  # the period's own F
            t_q = -ks.J.T @ (gain_rows(g.kp, ks.J) + gain_rows(g.kd, ks.N))
            t_v = -ks.J.T @ gain_rows(g.kd, ks.J) - (np.diag(p.joint_damping) if p.damped else 0)
            if work.gravity is not None:  # the feed-forward's ∂g/∂q against the plant's
                t_q = t_q + work.gravity.evaluate(q)[1] - pin.computeGeneralizedGravityDerivatives(
                    plant.model, plant_data, q)
            null_q = null_v = np.zeros((n, n))
            if work.null is not None:
                _, null_q, null_v = work.null.evaluate(q, v, ks.J, ks.H)
            geo_f, geo_o = ks.H @ force, ks.H @ decision
            mass_inv = np.linalg.inv(robot.mass_matrix(q))
            full_q, full_v = t_q + null_q + geo_f + geo_o, t_v + null_v
            rates = (_growth(mass_inv, full_q, full_v),
                     _growth(mass_inv, full_q - null_q, full_v - null_v),
                     _growth(mass_inv, full_q - geo_o, full_v),
                     _growth(mass_inv, full_q - geo_f, full_v))
            print(f"{t:5.2f}  {np.linalg.norm(decision):9.3g}  " +
                  "  ".join(f"{r:+7.2f}" for r in rates))
            if args.forces:
                tau_n = (work.null.evaluate(q, v, ks.J, ks.H)[0] if work.null is not None
                         else np.zeros(n))
                lam = np.linalg.pinv(ks.J @ mass_inv @ ks.J.T)  # (finite at a singularity)
                damping = -p.joint_damping * v if p.damped else np.zeros(n)
                print(f"       self-motion stiffness: {_self_motion_stiffness(ks.J, full_q):+.3g}"
                      f", without H F_o {_self_motion_stiffness(ks.J, full_q - geo_o):+.3g}"
                      " N m/rad")
                print(f"       F_o {_vector(decision)}, F {_vector(force)}, joint damping "
                      f"{_vector(lam @ ks.J @ mass_inv @ damping)}, null space "
                      f"{_vector(lam @ ks.J @ mass_inv @ tau_n)} N")
            if args.joints:
                spring = work.null.gains.stiffness if work.null is not None else np.zeros(n)
                print("       H F_o diagonal: " + " ".join(f"{x:.3g}" for x in np.diag(geo_o)))
                print("       posture spring: " + " ".join(f"{x:.3g}" for x in spring))
        tau = ctrl.step(t, q, v, trajectory(t))
        q, v = plant.step(q, v, tau, dt)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
