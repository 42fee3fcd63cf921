"""A study's ``results.csv``: read back, and opened for appending without losing anything.

A half-written last line (a crash while appending) is dropped on resume, but only in a file
whose first line is this study's header: a file ocr did not write (no newline, other columns)
is refused, never truncated. The file is opened without following a symbolic link. Cells a
spreadsheet would execute (``=``, ``+``, ``-``, ``@``, tab, CR) are written with a leading
apostrophe, which reading takes back off (:func:`ocr.safe_paths.guard_cell`).
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from ocr.exceptions import ResultsError
from ocr.safe_paths import guard_cell, open_no_follow, short_repr, unguard_cell
from ocr.studies.faults import decode_csv

__all__ = ["ResultsFile", "parse_lines", "read_results"]

RESULTS_FILE = "results.csv"


def _row(line: str) -> list[str]:
    return [unguard_cell(c) for c in next(csv.reader([line]), [])]


def parse_lines(text: str, path: Path) -> tuple[list[str] | None, list[dict[str, str]], int]:
    """Header, rows, and the length in bytes of the complete part (a half-written last line
    dropped).

    Raises:
        ResultsError: a line other than the last has the wrong number of fields.
    """
    complete = text.rfind("\n") + 1
    lines = text[:complete].splitlines()
    if not lines:
        return None, [], 0
    header = _row(lines[0])
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        cells = _row(line)
        if len(cells) != len(header):
            raise ResultsError(f"{path}: line {number} has {len(cells)} fields, the header "
                               f"{len(header)}; delete that line to resume")
        rows.append(dict(zip(header, cells, strict=True)))
    return header, rows, len(text[:complete].encode("utf-8"))


def read_results(path: str | Path) -> list[dict[str, str]]:
    """The rows of a study's ``results.csv`` (a folder or the file), as text by column.

    Raises:
        ResultsError: no such file, or a malformed line other than the last.
    """
    path = Path(path)
    path = path / RESULTS_FILE if path.is_dir() else path
    try:
        fd = open_no_follow(path, os.O_RDONLY, "a study results folder", ResultsError)
    except OSError:
        raise ResultsError(f"{path}: no results file; run the study first (ocr sweep)") from None
    with os.fdopen(fd, "rb") as f:
        text = decode_csv(f.read(), path)
    return parse_lines(text, path)[1]


def _line(cells: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([guard_cell(c) for c in cells])
    return buf.getvalue()


class ResultsFile:
    """``results.csv`` opened for appending, with its header checked and a partial line cut.

    Args:
        path: The file (created if missing; a symbolic link is refused).
        columns: The study's header.

    Raises:
        ResultsError: the file is a link or not a regular file, is not text, or is not this
            study's results (other columns, or no complete header line).
    """

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path, self.columns = path, columns
        try:
            fd = open_no_follow(path, os.O_RDWR | os.O_CREAT, "a study results folder",
                                ResultsError)
        except OSError as exc:
            raise ResultsError(f"cannot open {path} ({exc.strerror}); check the folder's "
                               "permissions or choose another --out") from None
        self._file = os.fdopen(fd, "r+b")
        try:
            self._open(columns)
        except BaseException:
            self._file.close()
            raise

    def _open(self, columns: list[str]) -> None:
        path = self.path
        text = decode_csv(self._file.read(), path)
        header, self.rows, size = parse_lines(text, path)
        if header is not None and header != columns:
            raise ResultsError(f"{path} has the columns of another study; pass another --out "
                               "or delete the file")
        if header is None and text and not _line(columns).startswith(text):
            raise ResultsError(f"{path} is not the results of this study (it starts with "
                               f"{short_repr(text[:60])}, not its header); ocr does not "
                               "truncate it: move it away or choose another --out")
        self._file.truncate(size)
        self._file.seek(size)
        if header is None:
            self._write(columns)

    def _write(self, cells: list[str]) -> None:
        self._file.write(_line(cells).encode("utf-8"))
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, row: dict[str, str]) -> None:
        """Write one row (flushed and synced) and keep it in :attr:`rows`."""
        self._write([row.get(c, "") for c in self.columns])
        self.rows.append({c: row.get(c, "") for c in self.columns})

    def close(self) -> None:
        """Close the file."""
        self._file.close()
