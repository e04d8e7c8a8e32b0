"""The packages of stable_metarl import one another one way only: no cycle, lazy imports included."""

import ast
from pathlib import Path

import stable_metarl

ROOT = Path(stable_metarl.__file__).parent


def unit_of(module: str) -> str | None:
    """stable_metarl.eval.metrics -> "eval"; a top-level module (config, cli) is its own unit."""
    parts = module.split(".")
    if parts[0] != "stable_metarl" or len(parts) < 2:
        return None
    return parts[1]


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Package -> the packages it imports anywhere in its files (inside functions too)."""
    graph: dict[str, set[str]] = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(root).with_suffix("")
        if rel.parts == ("__init__",):
            continue  # the package's own facade
        src_unit = rel.parts[0]
        package = ".".join(("stable_metarl", *rel.parts[:-1]))
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolve against this file's package
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    targets = [".".join([*base, node.module] if node.module else base)]
                else:
                    targets = [node.module or ""]
            else:
                continue
            for target in targets:
                unit = unit_of(target)
                if unit is not None and unit != src_unit:
                    graph.setdefault(src_unit, set()).add(unit)
    return graph


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the modules of stable_metarl it imports (``from pkg import mod`` counts as mod)."""
    modules = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root).with_suffix("").parts
        name = ".".join(("stable_metarl", *parts[:-1], *([] if parts[-1] == "__init__" else parts[-1:])))
        modules[name] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    target = sub if sub in modules else node.module
                    if target in modules and target != name:
                        graph.setdefault(name, set()).add(target)
            elif isinstance(node, ast.Import):
                graph.setdefault(name, set()).update(a.name for a in node.names if a.name in modules)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as a path [a, b, ..., a], or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_package_import_graph_has_no_cycle():
    graph = import_graph()
    assert "nn" in graph["sac"] and "symmetry" in graph["nn"]  # the walk sees the imports at all
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_module_import_graph_has_no_cycle():
    """Inside a package too: no two modules need each other (a lazy import hides such a loop)."""
    graph = module_graph()
    assert "stable_metarl.envs.toy_dynamics" in graph["stable_metarl.envs.batched"]
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_cycle_finder_finds_a_cycle_hidden_in_a_lazy_import(tmp_path):
    """Negative control: a function-level import that closes a loop is reported."""
    for pkg, body in {
        "a": "from stable_metarl.b import x\n",
        "b": "def f():\n    from stable_metarl.c import y\n",
        "c": "import stable_metarl.a\n",
    }.items():
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "mod.py").write_text(body)
    graph = import_graph(tmp_path)
    assert graph == {"a": {"b"}, "b": {"c"}, "c": {"a"}}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    (tmp_path / "c" / "mod.py").write_text("import numpy\n")
    assert find_cycle(import_graph(tmp_path)) is None
