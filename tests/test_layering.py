"""The packages' layering, read from their source: no import cycles (delayed imports inside functions
included), dependencies in one direction, and no package reaching into another's private modules.

The direction (``DESIGN.md``): colorproc imports nothing of ours; render3d may use colorproc;
halftone uses colorproc; halftone.press (the print job) uses all three; the algorithms of halftone
never import the print job (only the ``python -m halftone`` program does).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("colorproc", "halftone", "render3d")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(name: str, path: Path, modules) -> set[str]:
    """The modules of ours that ``name`` imports anywhere in its source. ``from pkg import sub``
    counts as an import of the submodule when ``sub`` is one, else of ``pkg`` itself."""
    is_package = path.name == "__init__.py"
    found = set()

    def nearest(target):
        while target and target not in modules:
            target = target.rpartition(".")[0]
        return target

    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(nearest(a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name if is_package else name.rpartition(".")[0]
                for _ in range(node.level - 1):
                    base = base.rpartition(".")[0]
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module
            for a in node.names:
                sub = f"{target}.{a.name}"
                found.add(sub if sub in modules else nearest(target))
    found.discard("")
    found.discard(name)
    return found


@pytest.fixture(scope="module")
def graph():
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_the_walker_sees_a_cycle():
    # the check itself can fail: a two-module loop and a three-module loop are found, a chain is not
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_walker_reads_delayed_and_relative_imports(graph):
    # a delayed import inside a function (halftone.press.overlap measures screens lazily)
    assert "halftone.press.tone" in graph["halftone.press.overlap"]
    # relative imports two levels up
    assert "halftone.screens" in graph["halftone.press.screening"]


def test_no_import_cycles(graph):
    assert _cycles(graph) == []


def _top(name):
    return name.split(".")[0]


def test_dependencies_flow_one_way(graph):
    wrong = []
    for name, deps in graph.items():
        for dep in deps:
            if _top(name) == "colorproc" and _top(dep) != "colorproc":
                wrong.append((name, dep))
            if _top(name) == "render3d" and _top(dep) == "halftone":
                wrong.append((name, dep))
            in_press = name == "halftone.press" or name.startswith("halftone.press.")
            if (_top(name) == "halftone" and not in_press and name != "halftone.cli"
                    and (dep.startswith("halftone.press") or _top(dep) == "render3d")):
                wrong.append((name, dep))
    assert wrong == []


def test_no_package_imports_another_packages_private_modules(graph):
    wrong = [(name, dep) for name, deps in graph.items() for dep in deps
             if _top(dep) != _top(name) and any(part.startswith("_") for part in dep.split(".")[1:])]
    assert wrong == []
