"""``ocr sweep``: run a study (a parameter grid and/or Monte Carlo samples over an experiment)
into a resumable CSV, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import Counter
from typing import TYPE_CHECKING

from ocr.cli.common import positive_int
from ocr.studies.study import MAX_RUNS
from ocr.tables import format_table

if TYPE_CHECKING:
    from ocr.studies.runner import StudyResult

__all__ = ["register", "summary_table"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep``."""
    p = sub.add_parser("sweep", help="run a study (grid / Monte Carlo over an experiment) into "
                       "a resumable results.csv; --list shows the bundled studies")
    p.add_argument("study", nargs="?", metavar="STUDY",
                   help="study file (.toml) or the name of a bundled study")
    p.add_argument("--list", action="store_true", help="list the bundled studies and exit")
    p.add_argument("--out", help="results folder (default results/studies/<name>)")
    p.add_argument("--workers", type=int, default=1,
                   help="local worker processes (default 1: in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler, e.g. tcp://127.0.0.1:8786 (needs ocr-control[dask])")
    p.add_argument("--duration", type=float,
                   help="override every run's simulated time [s], for a quick check")
    p.add_argument("--limit", type=int, metavar="K", help="only the first K runs (the others "
                   "are not built)")
    p.add_argument("--max-runs", type=positive_int, metavar="N", default=MAX_RUNS,
                   help=f"refuse a study of more runs (default {MAX_RUNS}), checked before any "
                   "run is built")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def _mm(values: list[float]) -> str:
    return f"{1e3 * statistics.fmean(values):.3f}" if values else "-"


def _floats(rows: list[dict[str, str]], column: str) -> list[float]:
    return [float(r[column]) for r in rows if r.get(column)]


def _flags(rows: list[dict[str, str]]) -> list[str]:
    """``"saturated"`` and ``"past limits"`` (anywhere in the run) of the runs that were, with
    their count when some of the pooled runs were not (thresholds of
    :mod:`ocr.experiments.flags`)."""
    from ocr.experiments.flags import LIMIT_TOLERANCE, SATURATION_WARNING

    counts = {
        "past limits": sum(1 for r in rows if r.get("limit_margin")
                           and float(r["limit_margin"]) < -LIMIT_TOLERANCE),
        "saturated": sum(1 for r in rows if r.get("saturation_fraction")
                         and float(r["saturation_fraction"]) >= SATURATION_WARNING),
    }
    return [word if n == len(rows) else f"{n} {word}" for word, n in counts.items() if n]


def summary_table(result: StudyResult) -> str:
    """One line per grid point (Monte Carlo samples pooled): status counts, with ``past
    limits`` and ``saturated`` when runs were (:mod:`ocr.experiments.flags`: beyond a position
    limit by more than 1e-3 rad or m somewhere in the run; some joint at its torque bound in at
    least 20 % of the samples), then over the completed runs the mean RMS of the true error
    |x_d - x| over the run and its second half [mm] (and the worst run's), the mean of the
    largest joint RMS torque [N m] and the mean time in saturation [%].

    Args:
        result: A :class:`~ocr.studies.runner.StudyResult`.
    """
    study = result.study
    mc_keys = {"sample"} | ({k for k, _ in study.monte_carlo.distributions}
                            if study.monte_carlo else set())
    keys = [c for c in study.param_columns if c not in mc_keys] + ["controller"]
    groups: dict[tuple, list[dict[str, str]]] = {}
    for row in result.rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    header = [*keys, "runs", "status", "rms [mm]", "rms 2nd half [mm]", "worst 2nd half [mm]",
              "tau_rms max [N m]", "saturated [%]"]
    lines = []
    for key, rows in groups.items():
        status = ", ".join([*(f"{n} {s}" for s, n in Counter(r["status"] for r in rows).items()),
                            *_flags(rows)])
        done = [r for r in rows if r["status"] == "completed"]
        half = _floats(done, "rms_error_2nd_half")
        tau, sat = _floats(done, "tau_rms_max"), _floats(done, "saturation_fraction")
        lines.append([*key, len(rows), status, _mm(_floats(done, "rms_error")), _mm(half),
                      f"{1e3 * max(half):.3f}" if half else "-",
                      f"{statistics.fmean(tau):.3f}" if tau else "-",
                      f"{100 * statistics.fmean(sat):.1f}" if sat else "-"])
    return format_table(header, lines)


def cmd_sweep(args: argparse.Namespace) -> int:
    from ocr.exceptions import ConfigError
    from ocr.experiments.outputs import probe_folder
    from ocr.studies.runner import default_out, run_study
    from ocr.studies.study_file import bundled_studies, resolve_study

    if args.list:
        studies = bundled_studies()
        print(format_table(["study", "description"], sorted(studies.items())))
        print("run one with `ocr sweep NAME` (or copy its file from the package and edit it)")
        return 0
    if args.scheduler is not None:
        from ocr.studies.executors import check_address

        check_address(args.scheduler)  # before the study is expanded or a folder is made
    if not args.study:
        raise ConfigError("ocr sweep needs a study file or a bundled study name; "
                          "see `ocr sweep --list`")
    if args.duration is not None:
        from ocr.sim.budget import check_duration

        check_duration(args.duration, "--duration")
    study = resolve_study(args.study)
    probe_folder(args.out or default_out(study))  # a read-only --out fails now, in one line
    result = run_study(study, args.out, workers=args.workers, scheduler=args.scheduler,
                       duration=args.duration, limit=args.limit, progress=not args.quiet,
                       max_runs=args.max_runs)
    print(f"study {study.name}: {len(result.rows)} runs ({result.skipped} already done, "
          f"{result.executed} executed)")
    print(summary_table(result))
    print(f"results: {result.csv_path}")
    errors = [r for r in result.rows if r["status"] == "error"]
    if errors:
        print(f"{len(errors)} run(s) failed on bad input; first: {errors[0]['message']}",
              file=sys.stderr)
        return 1
    return 0
