"""No import cycle in the installed package `coordbench` (every subpackage), counting the imports
inside functions too: each module's file is parsed, never imported, and its `coordbench.*`
imports (absolute and relative) are resolved to the package's own modules."""

from __future__ import annotations

import ast
import importlib.util
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def installed_packages() -> dict[str, Path]:
    """Each package the distribution installs (pyproject's list, as the wheel holds it) and the
    folder it is installed from, found by the import system (an editable install maps
    `coordbench.envs` to `envs/`); nested folders with an `__init__.py` are subpackages."""
    listed = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    out = {}
    for name in listed:
        spec = importlib.util.find_spec(name)  # imports only the parents (coordbench/__init__.py)
        assert spec is not None and spec.submodule_search_locations, f"{name} is not an installed package"
        out[name] = Path(list(spec.submodule_search_locations)[0])
    for name, folder in list(out.items()):
        for init in folder.rglob("__init__.py"):
            sub = init.parent.relative_to(folder).parts
            out.setdefault(".".join((name, *sub)), init.parent)
    return out


def package_modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the package: dotted name -> (file, whether it is a package's __init__)."""
    modules = {}
    for name, folder in installed_packages().items():
        modules[name] = (folder / "__init__.py", True)
        for path in folder.glob("*.py"):
            if path.name != "__init__.py":
                modules[f"{name}.{path.stem}"] = (path, False)
    return modules


def imports_of(name: str, path: Path, is_package: bool, known: set[str]) -> set[str]:
    """The package's modules that `name` imports anywhere in its file (module level, functions,
    `if TYPE_CHECKING` blocks alike). `from X import y` counts X, and X.y where that is a module.
    Importing a submodule runs its parents' __init__ too, so those count as well."""
    here = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            parts = target.split(".")
            for i in range(1, len(parts) + 1):  # the module and every parent package it runs
                candidate = ".".join(parts[:i])
                if candidate in known:
                    found.add(candidate)
    found.discard(name)
    # A package's own parents are running when it is imported: not an edge of a cycle.
    return {m for m in found if not name.startswith(m + ".")}


def import_graph() -> dict[str, set[str]]:
    modules = package_modules()
    known = set(modules)
    return {name: imports_of(name, path, pkg, known) for name, (path, pkg) in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph` as a path that returns to its start, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_the_walk_sees_every_subpackage_and_function_level_imports():
    graph = import_graph()
    for pkg in ("coordbench", "coordbench.envs", "coordbench.agents", "coordbench.mpc"):
        assert pkg in graph
    assert "coordbench.envs.parallel_env" in graph and "coordbench.agents.rollout" in graph
    # `torchrl_env` imports its module inside the function (TorchRL is heavy to import)
    assert "coordbench.envs.torchrl_batch" in graph["coordbench.envs"]


def test_finder_names_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle_in_the_package():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


ADAPTERS = ("coordbench.envs.parallel_env", "coordbench.envs.vector", "coordbench.envs.torchrl_batch")


def test_the_adapters_read_no_private_attribute_but_their_own():
    """The PettingZoo, vector and TorchRL envs sit on the core's public API (envs/core.py): none
    reads a `_private` attribute of anything but itself (another adapter's, the core's)."""
    modules = package_modules()
    for name in ADAPTERS:
        path, _ = modules[name]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                owner = node.value.id if isinstance(node.value, ast.Name) else None
                assert owner in ("self", "cls"), f"{name} line {node.lineno} reads {ast.unparse(node)}"
