"""Count the parameters and returns of public functions and methods that lack type hints.

``python scripts/type_hints.py`` lists them per file; tests/test_architecture.py requires none.
Public: module-level functions and methods of module-level classes whose names do not start
with an underscore (``__init__`` included); nested helper functions are not counted.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ocr"


def _public_functions(tree: ast.Module):
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node
        elif isinstance(node, ast.ClassDef):
            yield from (n for n in node.body if isinstance(n, (ast.FunctionDef,
                                                                ast.AsyncFunctionDef)))


def missing_hints(package: Path = PACKAGE) -> tuple[list[str], int]:
    """``(["file:function:param", ...], number of parameters and returns counted)``."""
    out, total = [], 0
    for path in sorted(package.rglob("*.py")):
        for fn in _public_functions(ast.parse(path.read_text(encoding="utf-8"))):
            if fn.name.startswith("_") and fn.name != "__init__":
                continue
            where = f"{path.relative_to(package.parent)}:{fn.name}"
            params = fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs
            for arg in params:
                if arg.arg in ("self", "cls"):
                    continue
                total += 1
                if arg.annotation is None:
                    out.append(f"{where}:{arg.arg}")
            if fn.name != "__init__":
                total += 1
                if fn.returns is None:
                    out.append(f"{where}:->")
    return out, total


if __name__ == "__main__":
    missing, counted = missing_hints()
    print("\n".join(missing))
    print(f"{len(missing)} of {counted} parameters and returns of public functions lack hints")
    sys.exit(1 if missing else 0)
