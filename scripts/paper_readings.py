"""Measure how each open point of the paper (math.md) changes the reproduction.

Runs the bundled paper experiment under alternative readings — K_o scalar or per axis, γ as a
flow gain or a per-sample step, the sign of K_i, the sensitivity model — and prints a Markdown
table of second-half RMS errors. Used for docs/reproduction.md:

    python scripts/paper_readings.py [--duration 20] [--workers 2]
"""

from __future__ import annotations

import argparse
import re
from concurrent.futures import ProcessPoolExecutor

from ocr.experiments.config import parse_config
from ocr.experiments.presets import paper_config
from ocr.experiments.runner import run_experiment

# (label, {regex on a line of paper.toml: replacement line})
VARIANTS = [
    ("as bundled: K_o = diag(17, 4), γ per sample, τ_o clamped, K_i = -4.8", {}),
    ("γ as a flow gain [1/s] (x 1/1000 of the above)",
     {r"^gamma_units = .*": 'gamma_units = "flow"'}),
    ("γ flow x 10", {r"^gamma_units = .*": 'gamma_units = "flow"',
                     r"^gamma = .*": "gamma = [3.0, 5.0]"}),
    ("γ flow x 100", {r"^gamma_units = .*": 'gamma_units = "flow"',
                      r"^gamma = .*": "gamma = [30.0, 50.0]"}),
    ("γ per sample, τ_o not clamped", {r"^sensitivity = .*":
                                       'sensitivity = "closed-loop"\nclamp_tau_o = false'}),
    ("K_o scalar 17", {r"^k_o = .*": "k_o = 17.0"}),
    ("K_o scalar 4", {r"^k_o = .*": "k_o = 4.0"}),
    ("K_i = +4.8", {r"^ki = .*": "ki = [4.8, 4.8]"}),
    ("K_i = 0", {r"^ki = .*": "ki = [0.0, 0.0]"}),
    ("reduced sensitivities (D = Σ, no PID feedback)", {r"^sensitivity = .*":
                                                         'sensitivity = "reduced"'}),
    # What the hardware adds (the plant only; the controller keeps the nominal model):
    ("the paper's encoders: 500 ppr x 4 x 159:1, velocity by differencing",
     {r"^substeps = 4.*": "substeps = 4\nencoder = {counts_per_rev = 318000, "
                          "velocity_from_positions = true}"}),
    ("plant masses ±20 % (seed 0)",
     {r"^substeps = 4.*": "substeps = 4\nmismatch = {mass = 0.2, seed = 0}"}),
    ("joint friction: viscous 0.01 N m s/rad, Coulomb 0.02 N m",
     {r"^substeps = 4.*": "substeps = 4\nfriction = {viscous = 0.01, coulomb = 0.02}"}),
]


def _variant_text(changes: dict[str, str]) -> str:
    text = paper_config().text
    for pattern, line in changes.items():
        text, count = re.subn(pattern, line, text, flags=re.MULTILINE)
        assert count == 1, pattern
    return text


def run_variant(args: tuple[str, dict[str, str], float]) -> tuple[str, dict]:
    label, changes, duration = args
    config = parse_config(_variant_text(changes), source="paper-variant")
    run = run_experiment(config, duration=duration)
    return label, run.summaries


def _cell(summary, axis: str) -> str:
    if not summary.completed:
        return summary.status
    return f"{summary.error[axis].rms_second_half * 1e3:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    jobs = [(label, changes, args.duration) for label, changes in VARIANTS]
    with ProcessPoolExecutor(args.workers) as pool:
        outcomes = list(pool.map(run_variant, jobs))
    print("| reading | PID x | PID z | PID+OC x | PID+OC z | PID+OC τ_o(T) [N m] |")
    print("|---|---|---|---|---|---|")
    for label, summaries in outcomes:
        pid, oc = summaries["pid"], summaries["pid+oc"]
        tau_o = ", ".join(f"{v:.3f}" for v in oc.tau_o_final) if oc.completed else "-"
        print(f"| {label} | {_cell(pid, 'x')} | {_cell(pid, 'z')} | {_cell(oc, 'x')} | "
              f"{_cell(oc, 'z')} | {tau_o} |")
    print(f"\nSecond-half RMS of the true error x_d - x [mm], {args.duration:g} s runs.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
