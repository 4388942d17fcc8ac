"""The package's layers: every import points down (or stays inside its own layer), and no
two modules import each other, directly or round a loop."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "drake_tt"

# Lowest first. Layers on one line are siblings: neither may import the other.
LAYERS = [
    ["core"],
    ["robot", "sim", "perception", "calibration"],
    ["planning"],
    ["control"],
    ["output"],
    ["evaluation"],
    ["app"],
]
LEVEL = {name: level for level, names in enumerate(LAYERS) for name in names}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every drake_tt module ``path`` imports, at the top or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("drake_tt"):
                for alias in node.names:
                    candidate = f"{node.module}.{alias.name}"
                    found.add(
                        candidate
                        if (PACKAGE.parent / candidate.replace(".", "/"))
                        .with_suffix(".py")
                        .exists()
                        else node.module
                    )
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("drake_tt")}
    return found


def layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LEVEL else None


def graph():
    edges = {}
    for path in PACKAGE.rglob("*.py"):
        edges[module_name(path)] = imports_of(path)
    return edges


def test_every_module_is_in_a_layer():
    loose = [
        m for m in graph()
        if layer_of(m) is None and m not in ("drake_tt", "drake_tt.__main__")
        and not m.startswith(("drake_tt.models", "drake_tt.data"))
    ]  # fmt: skip
    assert loose == []


def test_imports_point_down():
    upward = []
    for module, imported in graph().items():
        mine = layer_of(module)
        if mine is None:
            continue  # drake_tt/__init__ (the public API) and __main__ sit on top
        for other in imported:
            theirs = layer_of(other)
            if theirs is None:
                upward.append(f"{module} -> {other} (the package's top)")
            elif theirs != mine and LEVEL[theirs] >= LEVEL[mine]:
                upward.append(f"{module} ({mine}) -> {other} ({theirs})")
    assert upward == []


def test_no_import_cycles():
    edges = {m: {i for i in imported if i in graph_modules} for m, imported in graph().items()
             for graph_modules in [set(graph())]}  # fmt: skip
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(edges.get(node, ())):
            if nxt == node or nxt.startswith(node + "."):
                continue
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_the_architecture_page_shows_every_layer():
    page = (PACKAGE.parent / "docs" / "architecture.md").read_text()
    for names in LAYERS:
        for name in names:
            assert f"drake_tt/{name}/" in page, name
