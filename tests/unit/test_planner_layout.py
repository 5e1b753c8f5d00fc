"""The planner package's layout (issue 14): no import circle, shared layers below the methods, one folder per method.

Parses every module of ``planner/`` with ``ast`` (no import is executed) and builds the intra-package import graph,
function-level imports included. The layers and folders asserted here are the ones the package docstring
(``planner/__init__.py``) describes; a new module must be given a layer here and a line there.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "planner"

LAYERS = (
    ("planner",),
    ("planner.errors",),
    ("planner.geometry",),
    ("planner.ocp",),
    ("planner.world",),
    ("planner.base",),
    ("planner.dynamic",),
    ("planner.direct", "planner.method_a", "planner.method_b", "planner.hybrid"),
    ("planner.registry",),
    ("planner.process",),
    ("planner.__main__",),
)
"""Bottom to top: a module may import only from its own layer or a lower one (the package docstring's order)."""

METHOD_LAYER = LAYERS[7]
"""The methods, one place each (a module, or a folder whose ``method`` module holds the method's class): nothing
outside a method imports it but the registry."""

METHODS = ("planner.direct", "planner.method_a", "planner.method_b")
"""The methods that must be there (a method of the layer that is not yet there is not asked for)."""

REGISTRY = "planner.registry"


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of the package a dotted import target names (``planner.ocp.problem.DockingOCP`` ->
    ``planner.ocp.problem``), or None outside the package."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Modules of the package that module ``name`` imports, at any depth of its code."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level - 1 > len(base) - 1:
                    raise AssertionError(f"{path}: relative import beyond the top of the package")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets += [mod] + [f"{mod}.{a.name}" for a in node.names]
    found = {_resolve(t, modules) for t in targets if t == "planner" or t.startswith("planner.")}
    found.discard(None)
    found.discard(name)
    if name != "planner":
        found.discard("planner")  # the package itself: a docstring (asserted below), it imports nothing
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle as [a, b, ..., a], or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _in(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _layer(module: str) -> int | None:
    best, rank = -1, None
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if (module == prefix if prefix == "planner" else _in(module, prefix)) and len(prefix) > best:
                best, rank = len(prefix), i
    return rank


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_relative_imports_resolve_to_modules():
    modules = {"planner": Path("planner/__init__.py"), "planner.ocp": Path("planner/ocp/__init__.py"),
               "planner.ocp.problem": Path("planner/ocp/problem.py")}
    assert _resolve("planner.ocp.problem.DockingOCP", modules) == "planner.ocp.problem"
    assert _resolve("numpy", modules) is None


def test_no_import_circle(graph):
    cycle = _cycle(graph)
    assert cycle is None, "planner/ has an import circle: " + " -> ".join(cycle)


def test_every_module_has_a_layer(graph):
    missing = sorted(m for m in graph if _layer(m) is None)
    assert not missing, f"modules without a layer (add them to LAYERS and planner/__init__.py): {missing}"


def test_imports_go_down_the_layers(graph):
    up = sorted((m, d) for m, deps in graph.items() for d in deps
                if _layer(m) is not None and _layer(d) is not None and _layer(d) > _layer(m))
    assert not up, "imports that run up the layers: " + ", ".join(f"{m} -> {d}" for m, d in up)


def _entry(method: str) -> str:
    """The module holding a method's class: the method's module, or ``method`` in its folder."""
    return f"{method}.method" if (PACKAGE / method.rpartition(".")[2]).is_dir() else method


@pytest.mark.parametrize("method", METHODS)
def test_the_methods_are_there(graph, method):
    assert method in graph, f"{method} is missing"
    if method != "planner.direct":
        assert (PACKAGE / method.rpartition(".")[2]).is_dir(), f"{method} should be a folder of its own"
        assert _entry(method) in graph, f"{method}/ has no method.py holding its class"


@pytest.mark.parametrize("method", METHOD_LAYER)
def test_each_method_is_one_place(graph, method):
    """Only the registry reaches into a method; the shared layers and the other methods never do."""
    outside = sorted((m, d) for m, deps in graph.items() for d in deps
                     if _in(d, method) and not _in(m, method) and m != REGISTRY)
    assert not outside, f"{method} is imported from outside it: " + ", ".join(f"{m} -> {d}" for m, d in outside)


def test_registry_imports_only_each_methods_entry(graph):
    """The registry knows each method by its class's module, not by its internals."""
    assert REGISTRY in graph, f"{REGISTRY} is missing"
    entries = {_entry(m) for m in METHOD_LAYER}
    inner = sorted(d for d in graph[REGISTRY] if any(_in(d, m) for m in METHOD_LAYER) and d not in entries)
    assert not inner, f"the registry reaches into {inner}"


def test_package_inits_only_describe(graph):
    """Package ``__init__`` files are docstrings: importing ``planner.geometry.search`` loads nothing else."""
    for name, path in _modules().items():
        if path.name != "__init__.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        body = [n for n in tree.body if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))
                and not (isinstance(n, ast.ImportFrom) and n.module == "__future__")]
        assert not body, f"{path} should hold its docstring only"
        assert ast.get_docstring(tree), f"{path} needs a docstring saying what the folder holds"


def test_package_docstring_names_every_file():
    doc = ast.get_docstring(ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))) or ""
    missing = sorted(str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                     if p.name != "__init__.py" and str(p.relative_to(PACKAGE)) not in doc)
    assert not missing, f"planner/__init__.py does not describe {missing}"
