"""The package layers and import graph: `games` <- `marl` <- `league`, only the CLI imports all three, no cycles; module sizes.

Every import counts, those inside functions too: the graph is read from the source with `ast`,
not from what happens to be imported at run time. A name imported from a package (``from games
import make``) is followed to the module that defines it, through the package's ``__init__``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("games", "marl", "league")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _resolve_relative(module: str, is_package: bool, level: int, target: str | None) -> str:
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _raw_imports(module: str, path: Path) -> list[tuple[str, str | None, int]]:
    """(imported module, imported name or None, line) for every import statement in the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: list[tuple[str, str | None, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((alias.name, None, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            source = node.module or ""
            if node.level:
                source = _resolve_relative(module, path.name == "__init__.py", node.level, node.module)
            out.extend((source, alias.name, node.lineno) for alias in node.names)
    return out


def _graph() -> dict[str, dict[str, int]]:
    """module -> {module it imports: first line}, names taken from a package followed to their module."""
    modules = _modules()
    raw = {m: _raw_imports(m, p) for m, p in modules.items()}
    # What each package __init__ re-exports: name -> defining module.
    exports: dict[str, dict[str, str]] = {}
    for m, p in modules.items():
        if p.name == "__init__.py":
            exports[m] = {
                name: source for source, name, _ in raw[m] if name is not None and source in modules and source != m
            }

    def targets(source: str, name: str | None) -> list[str]:
        if name is not None and f"{source}.{name}" in modules:
            return [f"{source}.{name}"]
        if name is not None and source in exports and name in exports[source]:
            return [exports[source][name]]
        if source in modules:
            return [source]
        return []

    graph: dict[str, dict[str, int]] = {}
    for m, imports in raw.items():
        edges: dict[str, int] = {}
        for source, name, line in imports:
            for target in targets(source, name):
                if target != m:
                    edges.setdefault(target, line)
        graph[m] = edges
    return graph


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _layer(module: str) -> str:
    if module == "marl.cli" or module.startswith("marl.cli."):
        return "cli"
    return module.split(".")[0]


ALLOWED = {"games": {"games"}, "marl": {"games", "marl"}, "league": {"games", "marl", "league"},
           "cli": {"games", "marl", "league", "cli"}}


def test_the_graph_sees_function_level_imports() -> None:
    """The reader finds imports inside functions (a cycle hidden there is still found)."""
    graph = _graph()
    # marl.cli.train_cmd imports marl.train inside its handler, not at module level.
    source = (ROOT / "marl/cli/train_cmd.py").read_text(encoding="utf-8")
    assert "\n    from marl.train import" in source
    assert "marl.train" in graph["marl.cli.train_cmd"]


def test_no_import_cycles() -> None:
    """No two modules of games/marl/league import each other, directly or through others."""
    graph = _graph()
    cycles = _cycles(graph)
    details = []
    for component in cycles:
        members = set(component)
        edges = [f"{a} -> {b} (line {line})" for a in component for b, line in graph[a].items() if b in members]
        details.append("; ".join(edges))
    assert not cycles, "import cycles:\n" + "\n".join(details)


def test_layers_import_one_way() -> None:
    """games imports neither marl nor league; marl never imports league; only marl.cli imports all three."""
    graph = _graph()
    bad = [
        f"{a} -> {b} (line {line})"
        for a, edges in graph.items()
        for b, line in edges.items()
        if _layer(b) not in ALLOWED[_layer(a)]
    ]
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_private_imports_across_modules() -> None:
    """No module imports another module's `_private` name (a shared helper is made public where it lives)."""
    modules = _modules()
    bad = []
    for m, p in modules.items():
        for source, name, line in _raw_imports(m, p):
            if name and name.startswith("_") and not name.startswith("__") and source.split(".")[0] in PACKAGES:
                bad.append(f"{m}:{line} imports {source}.{name}")
    assert not bad, "\n".join(bad)


MAX_LINES = 700


def test_modules_are_short_or_say_why() -> None:
    """No module of games/marl/league is over 700 lines unless its docstring says why it is one thing."""
    long = []
    for m, p in _modules().items():
        text = p.read_text(encoding="utf-8")
        lines = text.count("\n")
        if lines > MAX_LINES:
            docstring = ast.get_docstring(ast.parse(text)) or ""
            if "One file:" not in docstring:
                long.append(f"{p.relative_to(ROOT)}: {lines} lines")
    assert not long, "modules over 700 lines without a 'One file:' note in the docstring:\n" + "\n".join(long)
