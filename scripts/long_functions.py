"""Functions of the package longer than a limit: ``python scripts/long_functions.py [N]``.

A function's length is its lines from ``def`` (its first decorator) to its last line,
docstring and nested functions included (a nested function is also counted alone). The
numba kernels' Python sources (``*_py``) are listed apart: they are one compiled loop
each, split only where the kernel is. Prints the functions over N lines (default 50),
longest first, and the counts over 50 and over 100.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lengths(package: Path) -> list[tuple[int, str, str]]:
    """(lines, "path:line", name) of every function and method under ``package``."""
    out = []
    for path in sorted(package.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                end = node.end_lineno or node.lineno
                where = f"{path.relative_to(ROOT)}:{node.lineno}"
                out.append((end - first + 1, where, node.name))
    return sorted(out, key=lambda r: (-r[0], r[1]))


def main(argv: list[str]) -> int:
    limit = int(argv[1]) if len(argv) > 1 else 50
    rows = lengths(ROOT / "imdrive_ros")
    kernels = [r for r in rows if r[2].endswith("_py")]
    others = [r for r in rows if not r[2].endswith("_py")]
    for title, group in (("functions", others), ("kernel sources (*_py)", kernels)):
        long = [r for r in group if r[0] > limit]
        print(f"{title} over {limit} lines: {len(long)}")
        for n, where, name in long:
            print(f"  {n:4d}  {where}  {name}")
    for n in (50, 100):
        print(
            f"over {n} lines: {sum(r[0] > n for r in rows)} ({sum(r[0] > n for r in kernels)} kernels)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
