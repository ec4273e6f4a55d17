"""gridwaves' modules import one another without a cycle, counting every import (those
inside functions too), between modules and between the packages that hold them. The
top-level ``gridwaves/__init__.py`` is every module's parent and only re-exports."""

import ast
from pathlib import Path

import gridwaves

PACKAGE = Path(gridwaves.__file__).parent


def module_name(path):
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path, modules):
    """The gridwaves modules a file imports (anywhere in it): for ``from X import a``, the
    module X.a when there is one, else X."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base)
    return {m for m in found if m.startswith("gridwaves")}


def graph(node_of):
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    edges = {}
    for name, path in modules.items():
        if name == "gridwaves":
            continue  # it hands out gridwaves.Simulation on first use, once the modules have loaded
        targets = {node_of(m) for m in imports(path, modules) if m in modules}
        edges.setdefault(node_of(name), set()).update(targets - {node_of(name)})
    return edges


def cycle(edges):
    """One cycle of the graph as a list of nodes, or None."""
    state, stack = {}, []

    def visit(n):
        state[n] = "open"
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == "open":
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        state[n] = "done"
        stack.pop()
        return None

    for n in sorted(edges):
        if n not in state and (found := visit(n)):
            return found
    return None


def package_of(module):
    """gridwaves.grid.solver -> gridwaves.grid; top-level modules stand for themselves."""
    parts = module.split(".")
    return ".".join(parts[:2])


def test_no_module_imports_itself_through_others():
    assert cycle(graph(lambda m: m)) is None, " -> ".join(cycle(graph(lambda m: m)))


def test_no_package_imports_itself_through_others():
    found = cycle(graph(package_of))
    assert found is None, " -> ".join(found)


def test_the_check_finds_a_cycle():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
