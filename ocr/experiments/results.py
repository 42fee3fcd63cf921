"""Results folders: every run's series, a summary and the configuration, written atomically.

Layout of a results folder::

    summary.json     {"format", "axes", "joints", "files": {name: {"npz", "csv"}},
                      "units": {..., "joints": {joint: {"position", "velocity", "torque"}}},
                      "thresholds": {"limit_tolerance", "saturation_warning"},
                      "controllers": {name: summarize(...).to_dict()},
                      "partial": [names of runs that did not complete],
                      "warnings": ["<name>: <warning>", ...], "extra_files": [...]}
    <file>.npz       every series of one run, plus controller, status, message, wall_time
                     and meta (a JSON string): the exact record, read back by read_results
    <file>.csv       t, q, v, x, x_d, e, tau, tau_task, tau_o, saturated, cost for other tools
    config.toml      the configuration of the experiment, if given

``<file>`` is a safe file name derived from the controller name (``"pid+oc"`` → ``pid_oc``);
``summary.json`` maps names to files. The folder is built in a hidden temporary sibling
(``.ocr-<pid>-*`` in the same parent) and renamed into place, so a failed or interrupted write
never leaves a half-written results folder, and an existing folder is never silently replaced.
A Ctrl-C during the write waits for it to finish; the leftovers of a process killed while
writing are removed the next time a results folder is written in the same parent (only folders
holding ocr's marker file: :func:`ocr.lifecycle.make_scratch`).
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import zipfile
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path, PurePosixPath

import numpy as np

from ocr.exceptions import ResultsError
from ocr.experiments.flags import THRESHOLDS
from ocr.experiments.results_folder import (
    FORMAT,
    check_writable,
    load_json,
    read_npz,
    read_summary,
    robot_ref_of,
)
from ocr.experiments.summary import axis_unit, summarize, units_of
from ocr.lifecycle import clean_stale_scratch, make_scratch, saving
from ocr.robots.joints import JointInfo
from ocr.safe_paths import inside, short_repr
from ocr.sim.simulate import SimResult

__all__ = ["FORMAT", "check_writable", "read_results", "read_summary", "robot_ref_of",
           "safe_names", "write_results"]

_OPTIONAL = ("e_true", "pose_d", "angle")
"""Series of orientation and pose tasks only (None for a position task: not written)."""
_SERIES = tuple(f.name for f in fields(SimResult)
                if f.name not in ("controller", "wall_time", "status", "message", "meta",
                                  *_OPTIONAL))
_RESERVED = {"summary", "config"}


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def safe_names(names: list[str]) -> dict[str, str]:
    """Distinct, portable file stems for controller names (``"pid+oc"`` → ``"pid_oc"``).

    Characters other than letters, digits, ``-`` and ``_`` become ``_``; stems that collide
    (ignoring case) or are reserved (``summary``, ``config``) get a numeric suffix.
    """
    out: dict[str, str] = {}
    used = set(_RESERVED)
    for name in names:
        stem = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "controller"
        candidate, k = stem, 2
        while candidate.lower() in used:
            candidate, k = f"{stem}-{k}", k + 1
        used.add(candidate.lower())
        out[name] = candidate
    return out


def _json_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _check(results: dict[str, SimResult], axes: Sequence[str], joint_names: list[str]) -> None:
    if not results:
        raise ResultsError("no results to write; run at least one controller")
    for name, res in results.items():
        k = len(res.t)
        for key in _SERIES + tuple(o for o in _OPTIONAL if getattr(res, o) is not None):
            if len(getattr(res, key)) != k:
                raise ResultsError(f"result {name!r}: series {key!r} has {len(getattr(res, key))}"
                                   f" samples but t has {k}; the result is inconsistent")
        if res.x.ndim != 2 or res.x.shape[1] != len(axes):
            raise ResultsError(f"result {name!r} has {res.x.shape[-1]} task columns but axes "
                               f"{axes!r} name {len(axes)}; pass the axes of the run")
        if res.tau.ndim != 2 or res.tau.shape[1] != len(joint_names):
            raise ResultsError(f"result {name!r} has {res.tau.shape[-1]} joints but "
                               f"{len(joint_names)} joint names were given; pass the robot's")


def _write_npz(path: Path, res: SimResult) -> None:
    try:
        meta = json.dumps(res.meta, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise ResultsError(f"meta of result {res.controller!r} cannot be stored as JSON "
                           f"({_one_line(exc)}); keep plain numbers, strings, lists and dicts"
                           ) from exc
    arrays = {key: np.asarray(getattr(res, key)) for key in _SERIES}
    arrays.update({key: np.asarray(getattr(res, key)) for key in _OPTIONAL
                   if getattr(res, key) is not None})
    np.savez(str(path), **arrays, controller=np.array(str(res.controller)),  # type: ignore[arg-type]
             status=np.array(str(res.status)), message=np.array(str(res.message)),
             wall_time=np.array(float(res.wall_time)), meta=np.array(meta))


def _csv_columns(res: SimResult, axes: Sequence[str], joints: list[str]
                 ) -> tuple[list[str], np.ndarray]:
    nq = res.q.shape[1] if res.q.ndim == 2 else 0
    q_names = joints if nq == len(joints) else [str(i) for i in range(nq)]
    header = ["t"] + [f"q_{j}" for j in q_names] + [f"v_{j}" for j in joints]
    header += [f"{p}_{a}" for p in ("x", "x_d", "e") for a in axes]
    header += [f"{p}_{j}" for p in ("tau", "tau_task", "tau_o", "saturated") for j in joints]
    header.append("cost")
    k = len(res.t)
    cols = [res.t, res.q, res.v, res.x, res.x_d, res.e,
            res.tau, res.tau_task, res.tau_o, res.saturated, res.cost]
    if res.e_true is not None and res.angle is not None:  # orientation and pose tasks
        header += [f"e_true_{a}" for a in axes] + ["angle"]
        cols += [res.e_true, res.angle]
    cols = [np.asarray(c, dtype=float) for c in cols]
    return header, np.hstack([c.reshape(k, c.shape[1] if c.ndim == 2 else 1) for c in cols])


def _write_csv(path: Path, res: SimResult, axes: Sequence[str], joints: list[str]) -> None:
    header, data = _csv_columns(res, axes, joints)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows([repr(v) for v in row] for row in data.tolist())  # shortest exact


def _extra_path(stage: Path, rel: str, taken: set[str]) -> Path:
    parts = PurePosixPath(rel).parts
    if (not parts or PurePosixPath(rel).is_absolute() or "\\" in rel
            or any(p in ("..", ".") or p.startswith(".") for p in parts)):
        raise ResultsError(f"extra file name {rel!r} must be a plain relative path inside the "
                           "results folder (no '..', no leading '.')")
    if rel.lower() in taken:
        raise ResultsError(f"extra file {rel!r} would replace a results file; rename it")
    return stage.joinpath(*parts)


def _fill(stage: Path, results: dict[str, SimResult], axes: Sequence[str], joints: list[str],
          config_text: str | None, extra_files: dict[str, bytes],
          joint_info: JointInfo | None) -> None:
    stems = safe_names(list(results))
    files = {name: {"npz": f"{stem}.npz", "csv": f"{stem}.csv"} for name, stem in stems.items()}
    for name, res in results.items():
        _write_npz(stage / files[name]["npz"], res)
        _write_csv(stage / files[name]["csv"], res, axes, joints)
    taken = {f.lower() for pair in files.values() for f in pair.values()}
    taken |= {"summary.json", "config.toml"}
    for rel, payload in extra_files.items():
        target = _extra_path(stage, rel, taken)
        taken.add(rel.lower())
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(bytes(payload))
    if config_text is not None:
        (stage / "config.toml").write_text(config_text, encoding="utf-8")
    summaries = {name: summarize(res, axes, joint_info) for name, res in results.items()}
    summary = {"format": FORMAT, "axes": axes if isinstance(axes, str) else list(axes),
               "joints": list(joints), "files": files,
               "units": units_of(joint_info, list(axes), [axis_unit(a) for a in axes]),
               "thresholds": THRESHOLDS,
               "controllers": {name: s.to_dict() for name, s in summaries.items()},
               "partial": [name for name, s in summaries.items() if not s.completed],
               "warnings": [f"{name}: {w}" for name, s in summaries.items() for w in s.warnings],
               "extra_files": sorted(extra_files)}
    (stage / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n",
                                        encoding="utf-8")


def write_results(out_dir: str | os.PathLike, results: dict[str, SimResult], *, axes: Sequence[str],
                  joint_names: list[str], config_text: str | None = None,
                  extra_files: dict[str, bytes] | None = None, overwrite: bool = False,
                  joint_info: JointInfo | None = None) -> Path:
    """Write a results folder atomically (see the module docstring for the layout).

    Args:
        out_dir: The folder to create; its parent is created if needed.
        results: Controller name → run, in display order (the first is the reference).
        axes: Task axes of the runs, e.g. ``"xz"``, or their labels (a pose task's
            ``("x", "y", "z", "rx", "ry", "rz")``).
        joint_names: Names of the n joints, for the CSV headers and the summary.
        config_text: Text of the experiment configuration, saved as ``config.toml``.
        extra_files: Relative path → bytes of further files (e.g. figures).
        overwrite: Replace an existing non-empty results folder (one with a valid
            ``summary.json``; any other folder is refused); the old one is deleted only once the
            new one is in place.
        joint_info: The arm's joints (:meth:`~ocr.robots.joints.JointInfo.of`): the units of
            each joint and the joint-limit figures and warnings of the summary (without it,
            revolute units and no limit check).

    Returns:
        The results folder.

    Raises:
        ResultsError: the folder exists (and ``overwrite`` is false) or is a file, the results
            are inconsistent with ``axes``/``joint_names``, or the disk refused the write.
    """
    joints = [str(j) for j in joint_names]
    _check(results, axes, joints)
    if joint_info is not None and list(joint_info.names) != joints:
        raise ResultsError(f"joint_info names {list(joint_info.names)} but joint_names are "
                           f"{joints}; pass the same robot's")
    out = check_writable(out_dir, overwrite=overwrite)
    with saving(f"the results to {out}"):  # a Ctrl-C now waits for the save (one line says so)
        return _write(out, results, axes, joints, config_text, extra_files, joint_info)


def _write(out: Path, results: dict[str, SimResult], axes: Sequence[str], joints: list[str],
           config_text: str | None, extra_files: dict[str, bytes] | None,
           joint_info: JointInfo | None = None) -> Path:
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_scratch(out.parent)  # what a process killed while saving left behind
        scratch = make_scratch(out.parent)
    except OSError as exc:
        raise ResultsError(f"cannot create results in {out.parent} ({_one_line(exc)}); "
                           "choose another --out") from exc
    aside = scratch / "old"
    moved_aside = False
    try:
        stage = scratch / "new"
        stage.mkdir()  # made by mkdir, not mkdtemp: honours the umask like any other folder
        _fill(stage, results, axes, joints, config_text, dict(extra_files or {}), joint_info)
        if out.exists():
            os.replace(out, aside)
            moved_aside = True
        os.replace(stage, out)
        moved_aside = False
    except OSError as exc:
        if moved_aside:
            try:
                os.replace(aside, out)
            except OSError:
                raise ResultsError(f"writing {out} failed ({_one_line(exc)}) and the old results "
                                   f"could not be put back; they are in {aside}") from exc
        shutil.rmtree(scratch, ignore_errors=True)
        raise ResultsError(f"cannot write results to {out} ({_one_line(exc)}); "
                           "check the disk and permissions or choose another --out") from exc
    except BaseException:
        if moved_aside:
            os.replace(aside, out)
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    shutil.rmtree(scratch, ignore_errors=True)
    return out


def _check_series(series: dict[str, np.ndarray], path: Path) -> None:
    lengths = {key: len(value) if value.ndim else -1 for key, value in series.items()}
    if len(set(lengths.values())) > 1:
        raise ResultsError(f"{path}: series have different lengths {lengths}; the results "
                           "folder is corrupt: rerun the experiment")
    bad = [key for key, value in series.items() if value.ndim > 2 or (
        key == "t" and value.ndim != 1) or value.dtype.kind not in "biuf"]
    if bad:
        raise ResultsError(f"{path}: the series {', '.join(bad)} have the wrong shape or type; "
                           "the results folder is corrupt: rerun the experiment")


def read_results(out_dir: str | os.PathLike) -> dict[str, SimResult]:
    """Read back the runs of a results folder, exactly as written (arrays, dtypes, meta).

    Only files inside the folder are read (no ``..``, no absolute path, no symbolic link); a
    tampered file (a header declaring more data than it holds, series of the wrong shape, meta
    that is not a table) is refused in one line.

    Returns:
        Controller name → run, in the order they were written.

    Raises:
        ResultsError: the folder is missing, incomplete or corrupt.
    """
    out = Path(out_dir)
    summary = read_summary(out)
    results: dict[str, SimResult] = {}
    for name, entry in summary["files"].items():
        path = inside(out, entry.get("npz"), f"{out / 'summary.json'} ({short_repr(name)})",
                      ResultsError)
        try:
            data = read_npz(path)
            series = {key: data[key] for key in _SERIES}
            series.update({key: data[key] for key in _OPTIONAL if key in data})
            meta = load_json(str(data["meta"][()]), f"the meta of {path}")
            if not isinstance(meta, dict):
                raise ValueError("meta is not a JSON object")
            res = SimResult(controller=str(data["controller"][()]),
                            wall_time=float(data["wall_time"][()]),
                            status=str(data["status"][()]), message=str(data["message"][()]),
                            meta=meta, **series)
        except (OSError, ValueError, KeyError, IndexError, TypeError, MemoryError,
                zipfile.BadZipFile) as exc:
            raise ResultsError(f"cannot read the {short_repr(name)} run from {path} "
                               f"({_one_line(exc)[:200]}); the results folder is corrupt: rerun "
                               "the experiment") from None
        _check_series(series, path)
        results[name] = res
    return results
