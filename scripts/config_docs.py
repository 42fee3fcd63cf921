"""Regenerate the key tables of docs/configuration.md from the schema and the registry.

The document holds each table between ``<!-- schema:NAME -->`` and ``<!-- /schema -->``
(NAME as in :func:`ocr.experiments.schema.markdown_tables`); this script rewrites what is in
between. ``python scripts/config_docs.py`` writes the file; ``--check`` exits 1 if it is stale
(tests/test_architecture.py runs the check).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from ocr.experiments.schema import markdown_tables

DOC = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"
BLOCK = re.compile(r"(<!-- schema:(?P<name>[\w:+.\-]+) -->\n)(?P<body>.*?)(<!-- /schema -->)",
                   re.DOTALL)


def render(text: str) -> str:
    """The document with every schema block regenerated.

    Raises:
        KeyError: a block names no table of the schema.
    """
    tables = markdown_tables()
    return BLOCK.sub(lambda m: f"{m.group(1)}{tables[m.group('name')]}\n{m.group(4)}", text)


def missing(text: str) -> list[str]:
    """Tables of the schema that the document has no block for."""
    present = {m.group("name") for m in BLOCK.finditer(text)}
    return sorted(set(markdown_tables()) - present)


def main(argv: list[str]) -> int:
    text = DOC.read_text(encoding="utf-8")
    new = render(text)
    if argv == ["--check"]:
        stale = new != text or missing(text)
        if stale:
            print(f"{DOC} is out of date (missing blocks: {missing(text) or 'none'}); run "
                  "python scripts/config_docs.py")
        return 1 if stale else 0
    DOC.write_text(new, encoding="utf-8")
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
