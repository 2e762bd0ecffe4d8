"""The layer rule, read from the source: imports only go down, and no two modules import each other.

    operators -> addon.batch -> addon.blender -> addon.render -> gpu_shaders -> addon.io -> addon.core

A module may import its own layer and any layer below it, never one above. The graph is built from the
AST of every module of ``addon/``, ``operators/`` and ``gpu_shaders/``, with the imports inside functions
too (a lazy import is still a dependency, and a cycle through one is still a cycle). No bpy needed.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = ("addon", "operators", "gpu_shaders")
#: Bottom to top; a module may import a layer at its own rank or lower.
LAYERS = ("addon.core", "addon.io", "gpu_shaders", "addon.render", "addon.blender", "addon.batch", "operators")
#: Names that would reach this package by an absolute import (product code imports itself relatively).
FIRST_PARTY = ("volray", "addon", "operators", "gpu_shaders", "bl_ext", "tools", "tests")


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def source_modules(root: Path = ROOT) -> dict:
    """Dotted module name (relative to the package root) -> (path, is a package)."""
    found = {}
    for folder in FOLDERS:
        for path in sorted((root / folder).rglob("*.py")):
            found[module_name(path, root)] = (path, path.name == "__init__.py")
    return found


def _base(importer: str, is_package: bool, level: int) -> str:
    """The package a relative import of ``level`` dots starts from ('' is the package root)."""
    parts = importer.split(".") if importer else []
    package = parts if is_package else parts[:-1]
    keep = len(package) - (level - 1)
    if keep < 0:
        raise ValueError(f"{importer}: a relative import of level {level} goes above the package root")
    return ".".join(package[:keep])


def _join(base: str, name: str) -> str:
    return f"{base}.{name}" if base and name else base or name


def imports_of(name: str, path: Path, is_package: bool, known) -> tuple[set, list]:
    """(first-party modules ``name`` imports, absolute imports of first-party names)."""
    edges, absolute = set(), []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            absolute += [a.name for a in node.names if a.name.split(".")[0] in FIRST_PARTY]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if (node.module or "").split(".")[0] in FIRST_PARTY:
                    absolute.append(node.module)
                continue
            base = _join(_base(name, is_package, node.level), node.module or "")
            for alias in node.names:
                target = _join(base, alias.name)  # `from . import engine` names a module
                if target in known:
                    edges.add(target)
                elif base in known:
                    edges.add(base)
    edges.discard(name)
    return edges, absolute


def import_graph(root: Path = ROOT) -> tuple[dict, dict]:
    modules = source_modules(root)
    graph, absolute = {}, {}
    for name, (path, is_package) in modules.items():
        graph[name], found = imports_of(name, path, is_package, modules)
        if found:
            absolute[name] = found
    return graph, absolute


def find_cycle(graph: dict) -> list:
    """One import cycle as a list of modules (first == last), or [] when the graph is acyclic."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        state[node] = "done"
        stack.pop()
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


def layer_of(name: str):
    """Rank of a module's layer (0 = addon.core), or None for modules in no layer (the package inits above)."""
    for rank, layer in enumerate(LAYERS):
        if name == layer or name.startswith(layer + "."):
            return rank
    return None


def upward_imports(graph: dict) -> list:
    """``importer -> imported`` edges that go up the layer order (or into a module in no layer)."""
    bad = []
    for importer, targets in sorted(graph.items()):
        rank = layer_of(importer)
        if rank is None:
            continue
        for target in sorted(targets):
            target_rank = layer_of(target)
            if target_rank is None or target_rank > rank:
                bad.append(f"{importer} -> {target}")
    return bad


# -- the rule ----------------------------------------------------------------------------------------------------


def test_every_source_module_is_in_a_layer():
    outside = [name for name in source_modules() if layer_of(name) is None and name not in ("addon", "")]
    assert outside == []


def test_the_graph_sees_lazy_and_package_imports():
    graph, _ = import_graph()
    assert "addon.core.choices" in graph["gpu_shaders"]  # from ..addon.core.choices import ...
    assert "gpu_shaders" in graph["addon.render.raycast"]  # from ... import gpu_shaders, inside functions
    assert "addon.blender.scene_draw" in graph["addon.blender.engine"]


def test_product_code_imports_itself_relatively():
    _, absolute = import_graph()
    assert absolute == {}


def test_no_import_cycles():
    graph, _ = import_graph()
    assert find_cycle(graph) == []


def test_imports_only_go_down_the_layers():
    graph, _ = import_graph()
    assert upward_imports(graph) == []


def test_the_pure_layers_import_nothing_above_them():
    """core imports nothing of the others; io only core (the strictest edges, named for the reader)."""
    graph, _ = import_graph()
    for name, targets in graph.items():
        if layer_of(name) == 0:
            assert all(layer_of(t) == 0 for t in targets), (name, targets)
        if layer_of(name) == 1:
            assert all(layer_of(t) in (0, 1) for t in targets), (name, targets)


def test_only_the_session_touches_blenders_handlers():
    """Every ``bpy.app.handlers`` entry and draw handler goes through ``addon/blender/session.py``, which
    removes them all on unregister; a module adding its own would be one unregister could miss."""
    session = ROOT / "addon" / "blender" / "session.py"
    found = [str(path.relative_to(ROOT)) for path, _ in source_modules().values() if path != session
             and any(word in path.read_text(encoding="utf-8") for word in ("app.handlers", "draw_handler_"))]
    assert found == []


# -- the checker itself ------------------------------------------------------------------------------------------


def test_the_checks_catch_a_cycle_and_an_upward_import():
    graph = {"addon.blender.a": {"addon.blender.b"}, "addon.blender.b": {"addon.blender.a"},
             "addon.render.c": {"addon.blender.a"}, "addon.core.d": set()}
    assert find_cycle(graph) == ["addon.blender.a", "addon.blender.b", "addon.blender.a"]
    assert upward_imports(graph) == ["addon.render.c -> addon.blender.a"]
    assert find_cycle({"x": {"y"}, "y": set()}) == []


def test_relative_imports_resolve_like_python(tmp_path):
    pkg = tmp_path / "addon" / "blender"
    pkg.mkdir(parents=True)
    (tmp_path / "addon" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from . import engine\n")
    (pkg / "engine.py").write_text("def f():\n    from ..core.camera import as_matrix\n    from . import viewport\n")
    (pkg / "viewport.py").write_text("from .engine import f\n")
    (tmp_path / "addon" / "core").mkdir()
    (tmp_path / "addon" / "core" / "__init__.py").write_text("")
    (tmp_path / "addon" / "core" / "camera.py").write_text("import numpy\n")
    graph, absolute = import_graph(tmp_path)
    assert graph["addon.blender"] == {"addon.blender.engine"}
    assert graph["addon.blender.engine"] == {"addon.core.camera", "addon.blender.viewport"}
    assert find_cycle(graph) == ["addon.blender.engine", "addon.blender.viewport", "addon.blender.engine"]
    assert absolute == {}
