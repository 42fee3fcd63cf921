"""What a study does with faults it did not cause: a run that raised something other than an
:class:`~ocr.exceptions.OcrError`, and a ``results.csv`` that is not text (binary, corrupt)."""

from __future__ import annotations

import codecs
from pathlib import Path

from ocr.exceptions import ResultsError

__all__ = ["decode_csv", "read_csv_text", "unexpected_message"]


def unexpected_message(exc: BaseException) -> str:
    """One line for an exception that is not an OcrError (a bug or a resource limit)."""
    text = " ".join(str(exc).split())
    if isinstance(exc, MemoryError):
        text = f"out of memory ({text or 'the run is too large'}); shorten or coarsen the run"
    return f"{type(exc).__name__}: {text}"[:500]


def read_csv_text(path: Path) -> str:
    """The text of a results CSV (the runner then drops a half-written last line).

    Raises:
        ResultsError: (one line) a complete line is not UTF-8 text or holds NUL bytes (a binary
            or corrupt file). OSError: the file cannot be read.
    """
    return decode_csv(path.read_bytes(), path)


def decode_csv(data: bytes, path: Path) -> str:
    """The text of a results CSV's bytes (see :func:`read_csv_text`).

    Raises:
        ResultsError: a complete line is not UTF-8 text or holds NUL bytes.
    """
    try:  # not final: a multi-byte character cut by a crash at the very end is fine
        text = codecs.getincrementaldecoder("utf-8")().decode(data, final=False)
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path} is not a text CSV (byte {exc.start} is not UTF-8: binary or "
                           "corrupt); move it away or choose another --out") from None
    if "\0" in text[:text.rfind("\n") + 1]:  # NULs in a half-written last line are dropped
        raise ResultsError(f"{path} holds NUL bytes (corrupt); move it away or choose another "
                           "--out")
    return text
