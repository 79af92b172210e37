"""The package's import graph: no cycles (imports inside functions included), and the
rooms import in one direction (core <- nodes; analysis and cli on top)."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "imdrive_ros"


def _modules() -> dict[str, Path]:
    out = {}
    for f in PKG.rglob("*.py"):
        parts = list(f.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def _graph() -> dict[str, set[str]]:
    """module -> the package modules it imports anywhere in its source."""
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in mods and t != name}
        graph[name] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def _parents_only(graph):
    """Drop the edge from a package to its own submodules (``from . import x`` in an
    ``__init__`` that lists its rooms is not a cycle of behaviour)."""
    return {m: {d for d in ds if not d.startswith(m + ".")} for m, ds in graph.items()}


def test_no_import_cycles_not_even_inside_functions():
    assert _cycles(_parents_only(_graph())) == []


def test_the_rooms_import_in_one_direction():
    graph = _graph()
    for m, deps in graph.items():
        if m.startswith(("imdrive_ros.core", "imdrive_ros.nodes")):
            bad = [
                d
                for d in deps
                if d.startswith(("imdrive_ros.analysis", "imdrive_ros.cli", "imdrive_ros.sim"))
            ]
            assert not bad, f"{m} imports {bad}"
        if m.startswith("imdrive_ros.analysis"):
            assert not [d for d in deps if d.startswith("imdrive_ros.cli")], m


# Exceptions used as control flow inside one module, never shown to a user: a fused run
# handed back to the stepwise path, a bag read handed to the slow reader.
_INTERNAL_SIGNALS = {"Fallback", "_NotFast", "_Corrupt"}


def _exception_classes() -> dict[str, list[str]]:
    """Every class of the package that derives from an exception: name -> its modules."""
    import importlib
    import inspect

    out: dict[str, list[str]] = {}
    for name, f in _modules().items():
        tree = ast.parse(f.read_text(encoding="utf-8"))
        defined = [n.name for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
        if not defined:
            continue
        mod = importlib.import_module(name)
        for cls_name in defined:
            cls = getattr(mod, cls_name, None)
            if inspect.isclass(cls) and issubclass(cls, BaseException):
                out.setdefault(cls_name, []).append(name)
    return out


def test_every_error_class_is_defined_once_below_the_one_root():
    import importlib

    from imdrive_ros.core.errors import ImdriveError

    classes = _exception_classes()
    assert len(classes) >= 9, classes  # the package's errors were found at all
    for name, where in classes.items():
        assert len(where) == 1, f"{name} is defined in {where}"
        if name in _INTERNAL_SIGNALS:
            continue
        cls = getattr(importlib.import_module(where[0]), name)
        assert issubclass(cls, ImdriveError), f"{where[0]}.{name} is not an ImdriveError"
