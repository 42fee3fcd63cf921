"""Which study a results folder holds: ``<folder>/.ocr.study.json``, checked before any write.

The record names the study, a hash of its resolved runs (their ids, without ``--duration`` or
``--limit``), those ids, and a hash of the ``study.toml`` copy ocr wrote. A folder holds one
study: another name, or the same name with none of the recorded runs (a different study that
happens to share the name), is refused. An edited study (a value added to its grid, say) keeps
the ids of its unchanged runs, so it resumes in its folder and its record is updated. ocr never
overwrites a ``study.toml`` it did not write, and never writes a study into an ``ocr run``
results folder.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ocr.studies.study import Study

import hashlib
import json
import os
from pathlib import Path

from ocr.exceptions import ResultsError
from ocr.safe_paths import open_no_follow

__all__ = ["IDENTITY_FILE", "StudyIdentity", "check_study_folder", "record_study",
           "refuse_run_folder"]

IDENTITY_FILE = ".ocr.study.json"
_FORMAT = 1


def _sha(text: str | bytes) -> str:
    return hashlib.sha256(text.encode("utf-8") if isinstance(text, str) else text).hexdigest()


class StudyIdentity:
    """The identity of a study: its name and the ids of its resolved runs.

    Args:
        name: Study name.
        run_ids: Ids of every run of the study (no ``--duration`` override, no ``--limit``).
        text: The study file's text (copied to ``study.toml``).
    """

    def __init__(self, name: str, run_ids: list[str], text: str) -> None:
        self.name, self.run_ids, self.text = name, sorted(run_ids), text
        self.runs_hash = _sha("\n".join(self.run_ids))

    @classmethod
    def of(cls, study: Study, runs: list | None = None) -> StudyIdentity:
        """The identity of a :class:`~ocr.studies.study.Study`.

        Args:
            study: The study.
            runs: ``study.runs()`` if already expanded (without a ``duration`` override).
        """
        runs = study.runs() if runs is None else runs
        return cls(study.name, [run.run_id for run in runs], study.text)

    def record(self) -> dict:
        return {"format": _FORMAT, "written_by": "ocr", "name": self.name,
                "runs_hash": self.runs_hash, "study_toml_sha256": _sha(self.text),
                "run_ids": self.run_ids}


def _read_record(folder: Path) -> dict | None:
    path = folder / IDENTITY_FILE
    if not path.exists() and not path.is_symlink():
        return None
    try:
        fd = open_no_follow(path, os.O_RDONLY, "a study results folder", ResultsError)
        with os.fdopen(fd, encoding="utf-8") as f:
            data = json.loads(f.read())
        if not isinstance(data, dict) or not isinstance(data.get("name"), str):
            raise ValueError("not a study record")
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{path} is unreadable or not written by ocr ({type(exc).__name__});"
                           " delete it only if this folder holds no other study, or choose "
                           "another --out") from None
    return data


def _read_bytes(path: Path) -> bytes:
    """A file of the folder, never through a link, never blocking on a FIFO."""
    with os.fdopen(open_no_follow(path, os.O_RDONLY, "a study results folder", ResultsError),
                   "rb") as f:
        return f.read()


def refuse_run_folder(folder: str | os.PathLike) -> None:
    """Refuse an ``ocr run`` results folder (one with its ``summary.json``) as a study's.

    Raises:
        ResultsError: it is one.
    """
    path = Path(folder) / "summary.json"
    try:
        data = json.loads(_read_bytes(path))
    except (OSError, ValueError, RecursionError, ResultsError):
        return
    if isinstance(data, dict) and "controllers" in data and "files" in data:
        raise ResultsError(f"{path.parent} holds the results of `ocr run` (summary.json); a "
                           "study needs a folder of its own: choose another --out")


def check_study_folder(folder: str | os.PathLike, identity: StudyIdentity,
                       results_file: str = "results.csv", study_file: str = "study.toml"
                       ) -> bool:
    """Refuse a folder that holds something else than this study; call it under the lock.

    Args:
        folder: The results folder (existing).
        identity: The study about to be written there.
        results_file: Name of the CSV in the folder.
        study_file: Name of the study copy in the folder.

    Returns:
        Whether ``study.toml`` may be (re)written: false when it already holds the same text.

    Raises:
        ResultsError: the folder is an ``ocr run`` results folder, holds another study, or has a
            ``study.toml`` that ocr did not write.
    """
    folder = Path(folder)
    refuse_run_folder(folder)
    record = _read_record(folder)
    copy = folder / study_file
    if record is not None:
        if record["name"] != identity.name:
            raise ResultsError(f"{folder} holds the study {record['name']!r}, not "
                               f"{identity.name!r}; choose another --out")
        same = record.get("runs_hash") == identity.runs_hash
        if not same and not set(record.get("run_ids") or ()) & set(identity.run_ids):
            raise ResultsError(f"{folder} holds another study named {identity.name!r} (none of "
                               "its runs is one of this one's); choose another --out or rename "
                               "the study")
    if copy.exists() or copy.is_symlink():
        try:
            text = _read_bytes(copy)
        except OSError as exc:
            raise ResultsError(f"{copy} cannot be read ({exc.strerror}); choose another --out"
                               ) from None
        if text == identity.text.encode("utf-8"):
            return False
        written = record is not None and record.get("study_toml_sha256") == _sha(text)
        legacy = record is None and (folder / results_file).is_file()  # before the record
        if not (written or legacy):
            raise ResultsError(f"{copy} was not written by ocr; it is not replaced: choose "
                               "another --out (ocr keeps a copy of the study there)")
    return True


def record_study(folder: str | os.PathLike, identity: StudyIdentity) -> None:
    """Write (or update) the folder's study record, atomically."""
    folder = Path(folder)
    tmp = folder / f"{IDENTITY_FILE}.{os.getpid()}.tmp"
    fd = open_no_follow(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, "a study results folder",
                        ResultsError)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(json.dumps(identity.record(), indent=1) + "\n")
    os.replace(tmp, folder / IDENTITY_FILE)  # replaces a link itself, never its target
