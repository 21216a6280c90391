"""server/worlds imports form no cycle, so any of its modules can be imported first."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

WORLDS = Path(__file__).resolve().parents[2] / "server" / "worlds"
MODULES = sorted(p.stem for p in WORLDS.glob("*.py") if p.stem != "__init__")


def imports_of(module: str) -> set[str]:
    """The server.worlds modules `module` imports, at any level (TYPE_CHECKING included)."""
    tree = ast.parse((WORLDS / f"{module}.py").read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("server.worlds."):
            found.add(node.module.split(".")[2])
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[2] for a in node.names if a.name.count(".") >= 2}
    return found


def test_the_worlds_package_has_no_import_cycle():
    graph = {m: imports_of(m) for m in MODULES}
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, f"import cycle: {' -> '.join((*path, module))}"
        if module in done:
            return
        for dep in sorted(graph[module]):
            visit(dep, (*path, module))
        done.add(module)

    for module in MODULES:
        visit(module, ())


def test_the_world_api_is_one_import():
    world = importlib.import_module("server.worlds.world")
    for name in world.__all__:
        assert hasattr(world, name), name
