"""The import graph keeps its shape: a pure core, a worker that never imports the server, no cycles.

- `roadlab_core` imports no web or database stack and neither process package (checked in a
  fresh interpreter by importing every core module, and in the source of every import);
- `rig_worker` never imports `server`;
- the worker's modules load no web or database stack and no `server` (fresh interpreter);
- the module-level imports of server/, rig_worker/ and roadlab_core/ form no cycle, nor do they
  with the imports inside functions added (a cycle hidden in a function is still a cycle);
- in server/ and roadlab_core/, an import inside a function has a comment in that function
  saying why it is imported there.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Collection, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("server", "rig_worker", "roadlab_core")
CORE_FORBIDDEN = (
    "fastapi",
    "starlette",
    "sqlalchemy",
    "pydantic",
    "alembic",
    "uvicorn",
    "server",
    "rig_worker",
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources(package: str) -> Iterator[tuple[str, Path, ast.Module]]:
    for path in sorted((ROOT / package).rglob("*.py")):
        yield _module_name(path), path, ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """Absolute names an import statement names: `import a.b` -> a.b; `from a import b` -> a.b and a."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ""
    if node.level:
        anchor = module.split(".") if is_package else module.split(".")[:-1]
        anchor = anchor[: len(anchor) - (node.level - 1)]
        base = ".".join([*anchor, base] if base else anchor)
    return [base] + [f"{base}.{alias.name}" for alias in node.names]


def _all_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node


def _module_level_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """Imports that run when the module is imported (top level, inside try/if, not TYPE_CHECKING)."""
    todo: list[ast.stmt] = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If):
            todo.extend(node.orelse if _is_type_checking(node) else [*node.body, *node.orelse])
        elif isinstance(node, ast.Try):
            todo.extend([*node.body, *node.orelse, *node.finalbody])
            for handler in node.handlers:
                todo.extend(handler.body)


def _top(name: str) -> str:
    return name.split(".", 1)[0]


def test_core_modules_load_no_web_or_database_stack() -> None:
    """Import every roadlab_core module in a fresh interpreter; none of the forbidden packages may load."""
    code = f"""
import importlib, json, pkgutil, sys
import roadlab_core
names = [m.name for m in pkgutil.walk_packages(roadlab_core.__path__, "roadlab_core.")]
for name in names:
    importlib.import_module(name)
loaded = sorted({{m.split(".")[0] for m in sys.modules}} & set({list(CORE_FORBIDDEN)!r}))
print(json.dumps({{"modules": names, "forbidden": loaded}}))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300, check=True
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(result["modules"]) > 10  # the walk found the core (signal, wire, ...)
    assert result["forbidden"] == []


def test_core_source_never_imports_the_stack_or_the_processes() -> None:
    offending = []
    for module, path, tree in _sources("roadlab_core"):
        for node in _all_imports(tree):
            for name in _imported(node, module, path.name == "__init__.py"):
                if _top(name) in CORE_FORBIDDEN:
                    offending.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {name}")
    assert offending == []


def test_rig_worker_never_imports_server() -> None:
    offending = []
    for module, path, tree in _sources("rig_worker"):
        for node in _all_imports(tree):
            for name in _imported(node, module, path.name == "__init__.py"):
                if _top(name) == "server":
                    offending.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {name}")
    assert offending == []


def test_worker_modules_load_no_web_or_database_stack() -> None:
    """The worker process's modules, imported in a fresh interpreter, load neither `server` nor the web stack."""
    code = f"""
import importlib, json, sys
for name in ("rig_worker.worker", "rig_worker.client", "rig_worker.backends.sim", "rig_worker.cli"):
    importlib.import_module(name)
print(json.dumps(sorted({{m.split(".")[0] for m in sys.modules}} & set({list(CORE_FORBIDDEN)!r}))))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300, check=True
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == ["rig_worker"]


def _type_only(tree: ast.Module) -> set[int]:
    """ids of the imports under `if TYPE_CHECKING:` (they never run)."""
    return {
        id(n)
        for branch in ast.walk(tree)
        if isinstance(branch, ast.If) and _is_type_checking(branch)
        for n in ast.walk(branch)
        if n not in branch.orelse
    }


def _import_graph(*, inside_functions: bool = False) -> dict[str, set[str]]:
    """module -> project modules it imports at module level (names that are not modules are dropped);
    with `inside_functions`, also the imports that run inside its functions (never TYPE_CHECKING ones)."""
    trees = {module: (path, tree) for package in PACKAGES for module, path, tree in _sources(package)}
    graph: dict[str, set[str]] = {module: set() for module in trees}
    for module, (path, tree) in trees.items():
        if inside_functions:
            type_only = _type_only(tree)
            nodes = [n for n in _all_imports(tree) if id(n) not in type_only]
        else:
            nodes = list(_module_level_imports(tree))
        for node in nodes:
            for name in _imported(node, module, path.name == "__init__.py"):
                if name in trees and name != module:
                    graph[module].add(name)
                    graph[module].update(_packages_run_by(name, module, trees))
    return graph


def _packages_run_by(name: str, importer: str, modules: Collection[str]) -> set[str]:
    """The packages whose __init__ runs when `importer` imports `name` (a.b.c runs a and a.b), leaving
    out the importer's own packages (already being imported when it runs)."""
    parts = name.split(".")
    out = set()
    for i in range(1, len(parts)):
        package = ".".join(parts[:i])
        if package in modules and importer != package and not importer.startswith(package + "."):
            out.add(package)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    # x imports p.t, and p/__init__ imports x: importing x first fails (a partially initialised x)
    modules = {"x", "p", "p.t"}
    graph = {"x": {"p.t"} | _packages_run_by("p.t", "x", modules), "p": {"x", "p.t"}, "p.t": set()}
    assert _cycles(graph) == [["p", "x"]]
    assert _packages_run_by("p.t", "p.u", modules) == set()  # inside p, p is already running


def test_no_import_cycle_among_project_modules() -> None:
    graph = _import_graph()
    assert len(graph) > 100 and any(graph.values())  # the walk saw the project and its imports
    assert _cycles(graph) == []


def test_no_import_cycle_hidden_inside_functions() -> None:
    hidden = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import server.db\n\ndef f():\n    import server.runs\n"
    tree = ast.parse(hidden)
    type_only = _type_only(tree)
    kept = [n for n in _all_imports(tree) if id(n) not in type_only]
    named = [name for n in kept for name in _imported(n, "server.campaigns.scheduler", False)]
    assert [name for name in named if _top(name) in PACKAGES] == ["server.runs"]  # TYPE_CHECKING left out
    graph = _import_graph(inside_functions=True)
    assert sum(map(len, graph.values())) > sum(map(len, _import_graph().values()))  # local imports seen
    assert _cycles(graph) == []


def _explained_lines(tree: ast.Module, lines: list[str]) -> set[int]:
    """Line numbers (1-based) of every function whose body has a comment that speaks of importing."""
    explained: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno is not None:
            body = lines[node.lineno - 1 : node.end_lineno]
            if any("#" in line and "import" in line.split("#", 1)[1] for line in body):
                explained.update(range(node.lineno, node.end_lineno + 1))
    return explained


# The worker's own local imports are its engineers' to sort out (tracked separately); the
# server and the core keep none without a reason.
@pytest.mark.parametrize("package", ["server", "roadlab_core"])
def test_function_local_project_imports_name_their_reason(package: str) -> None:
    unexplained = []
    for module, path, tree in _sources(package):
        lines = path.read_text(encoding="utf-8").splitlines()
        module_level = {id(n) for n in _module_level_imports(tree)}
        type_only = {
            id(n)
            for branch in ast.walk(tree)
            if isinstance(branch, ast.If) and _is_type_checking(branch)
            for n in ast.walk(branch)
        }
        explained = _explained_lines(tree, lines)
        for node in _all_imports(tree):
            if id(node) in module_level or id(node) in type_only:
                continue
            names = _imported(node, module, path.name == "__init__.py")
            if not any(_top(name) in PACKAGES for name in names):
                continue
            if "#" not in lines[node.lineno - 1] and node.lineno not in explained:
                unexplained.append(
                    f"{path.relative_to(ROOT)}:{node.lineno}: {lines[node.lineno - 1].strip()}"
                )
    assert unexplained == []
