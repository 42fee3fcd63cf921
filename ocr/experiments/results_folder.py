"""A results folder's ``summary.json`` (its manifest), read defensively, the check that
``--overwrite`` replaces only what ocr wrote there, and the robot a saved run names.

``summary.json`` lists every file ocr wrote in the folder: per run an ``.npz`` and a ``.csv``
(``files``), the figures and other extras (``extra_files``), and itself and ``config.toml``.
The names must stay inside the folder. A folder holding anything else (a ``thesis.tex``, an
``analysis/`` folder, notes) is never replaced: ``--overwrite`` refuses and lists those files.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np

from ocr.exceptions import ResultsError
from ocr.experiments.outputs import probe_folder
from ocr.robots import RobotRef, is_urdf_path
from ocr.safe_paths import inside, open_no_follow, short_repr

__all__ = ["FORMAT", "check_writable", "foreign_files", "load_json", "manifest", "read_npz",
           "read_summary", "robot_ref_of"]

FORMAT = 1
"""Version of the results-folder layout, stored in ``summary.json``."""
_MAX_SUMMARY = 64 << 20  # [bytes]


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def load_json(text: str, what: str) -> object:
    """``json.loads`` with every failure (syntax, absurd nesting) one ResultsError line."""
    try:
        return json.loads(text)
    except RecursionError:
        raise ResultsError(f"{what} is nested too deeply to be ocr's; the folder was edited: "
                           "rerun the experiment") from None
    except ValueError as exc:
        raise ResultsError(f"{what} is not valid JSON ({_one_line(exc)[:200]}); rerun the "
                           "experiment") from None


def read_summary(out_dir: str | os.PathLike) -> dict:
    """The parsed ``summary.json`` of a results folder, its file names checked to stay inside.

    Raises:
        ResultsError: the folder does not exist, has no readable summary, or the summary names
            a file outside the folder.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise ResultsError(f"results folder {out} does not exist; check --out or run the "
                           "experiment first")
    path = out / "summary.json"
    try:  # never through a link, never a FIFO: the folder's own file only
        with os.fdopen(open_no_follow(path, os.O_RDONLY, "a results folder", ResultsError),
                       "rb") as f:
            if os.fstat(f.fileno()).st_size > _MAX_SUMMARY:
                raise OSError("larger than 64 MB")
            text = f.read().decode("utf-8")
    except (OSError, ValueError, ResultsError) as exc:
        raise ResultsError(f"{out} has no readable summary.json ({_one_line(exc)}); is it an "
                           "ocr results folder?") from None
    summary = load_json(text, str(path))
    if (not isinstance(summary, dict) or not isinstance(summary.get("files"), dict)
            or summary.get("format") != FORMAT):
        raise ResultsError(f"{path} is not an ocr results summary of format {FORMAT}; rerun the "
                           "experiment")
    for name, entry in summary["files"].items():
        if not isinstance(entry, dict):
            raise ResultsError(f"{path}: the entry of {short_repr(name)} is not a table; rerun "
                               "the experiment")
        for key in ("npz", "csv"):
            if key in entry:
                inside(out, entry[key], f"{path} ({short_repr(name)})", ResultsError)
    extras = summary.get("extra_files", [])
    if not isinstance(extras, list):
        raise ResultsError(f"{path}: extra_files is not a list; rerun the experiment")
    for rel in extras:
        inside(out, rel, str(path), ResultsError)
    return summary


def manifest(summary: dict) -> set[str]:
    """The relative paths (POSIX) of every file ocr wrote in a results folder."""
    names = {"summary.json", "config.toml"}
    for entry in summary["files"].values():
        names |= {str(entry[k]) for k in ("npz", "csv") if k in entry}
    names |= {str(rel) for rel in summary.get("extra_files", [])}
    return {str(PurePosixPath(n)) for n in names}


def foreign_files(out: Path, summary: dict) -> list[str]:
    """The files and folders in ``out`` that its manifest does not list (links included, never
    followed)."""
    listed = manifest(summary)
    folders = {str(p) for n in listed for p in PurePosixPath(n).parents if str(p) != "."}
    foreign = []
    for root, dirs, files in os.walk(out):
        rel_root = Path(root).relative_to(out)
        for d in list(dirs):
            rel = (rel_root / d).as_posix()
            if rel not in folders or os.path.islink(os.path.join(root, d)):
                foreign.append(rel + "/")
                dirs.remove(d)
        foreign += [(rel_root / f).as_posix() for f in files
                    if (rel_root / f).as_posix() not in listed
                    or os.path.islink(os.path.join(root, f))]
    return sorted(foreign)


def _check_members(handle) -> None:
    """Refuse an archive whose array headers declare more data than it holds (a tampered header
    would make the load allocate terabytes)."""
    from numpy.lib import format as npformat

    with zipfile.ZipFile(handle) as zf:
        for info in zf.infolist():
            with zf.open(info) as member:
                version = npformat.read_magic(member)
                read = (npformat.read_array_header_1_0 if version == (1, 0)
                        else npformat.read_array_header_2_0)
                shape, _, dtype = read(member)
            declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if declared > info.file_size:
                raise ValueError(f"{info.filename} declares {declared} bytes of data but holds "
                                 f"{info.file_size}")
    handle.seek(0)


def read_npz(path: Path) -> dict:
    """The arrays of an ``.npz`` inside a results folder: no pickles, no symbolic link, no
    header declaring more data than the archive holds.

    Raises:
        ResultsError: a link or not a regular file. ValueError, OSError,
            zipfile.BadZipFile: a corrupt archive.
    """
    fd = open_no_follow(path, os.O_RDONLY, "a results folder", ResultsError)
    with os.fdopen(fd, "rb") as handle:
        _check_members(handle)
        with np.load(handle, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}


def check_writable(out_dir: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """The absolute results folder, if results may be written there; check before a long run.

    Raises:
        ResultsError: the path is a file, or a non-empty folder and ``overwrite`` is false, or a
            non-empty folder that is not an ocr results folder or holds files ocr did not write
            (they are listed), or it cannot be written.
    """
    out = Path(out_dir).absolute()
    if out.is_file() or (out.is_symlink() and not out.exists()):
        raise ResultsError(f"{out} exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise ResultsError(f"{out} exists; pass --overwrite to replace it or choose another "
                               "--out")
        try:
            summary = read_summary(out)
        except ResultsError:
            raise ResultsError(f"{out} is not an ocr results folder (no valid summary.json); "
                               "refusing to replace it: choose another --out") from None
        foreign = foreign_files(out, summary)
        if foreign:
            shown = ", ".join(foreign[:10]) + (f" and {len(foreign) - 10} more"
                                                if len(foreign) > 10 else "")
            raise ResultsError(f"{out} holds files ocr did not write ({shown}); --overwrite "
                               "replaces only ocr's results: move them out or choose another "
                               "--out")
    probe_folder(out)
    return out


def robot_ref_of(meta: dict, results_dir: Path | None = None) -> RobotRef:
    """The robot a saved run used, from its ``meta``: the ``[robot]`` table the runner stores
    (older folders: a name or path with ``frame``, ``axes``, ``lock`` and ``locked``). A relative
    path that does not exist is also looked up in ``results_dir``.

    Raises:
        ResultsError: the metadata names no robot.
    """
    table = meta.get("robot")
    if isinstance(table, str) and table:  # results written before the [robot] table was stored
        lock = meta.get("lock")
        if not lock:
            lock = None if meta.get("locked", True) else {}
        key = "path" if is_urdf_path(table) else "name"
        table = {key: table, "frame": meta.get("frame"), "axes": meta.get("axes"), "lock": lock}
    if not isinstance(table, dict) or not (table.get("name") or table.get("path")):
        raise ResultsError("the run's metadata names no robot; replay needs results written by "
                           "`ocr run` (meta key 'robot')")
    table = {k: v for k, v in table.items() if v is not None}
    path = table.get("path")
    if path and results_dir is not None and not Path(path).is_absolute():
        if not Path(path).exists() and (Path(results_dir) / path).exists():
            table["path"] = str(Path(results_dir) / path)
    return RobotRef.from_table(table)
