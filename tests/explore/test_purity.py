"""server/explore is a pure engine: numpy, numba and the standard library, and no file I/O."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ENGINE = Path(__file__).resolve().parents[2] / "server" / "explore"
MODULES = sorted(ENGINE.glob("*.py"))

ALLOWED_THIRD_PARTY = {"numpy", "numba"}
FORBIDDEN = {
    "fastapi", "sqlalchemy", "alembic", "viser", "starlette", "uvicorn", "websockets",
    "PIL", "yaml", "logging", "pydantic", "pydantic_settings", "httpx", "requests", "tqdm",
}  # fmt: skip
# Standard-library modules that exist to reach files, processes or the network.
IO_MODULES = {
    "os", "pathlib", "shutil", "tempfile", "glob", "io", "pickle", "shelve", "sqlite3",
    "subprocess", "socket", "urllib", "http", "csv", "json", "gzip", "bz2", "lzma",
    "zipfile", "tarfile", "mmap", "fileinput",
}  # fmt: skip
IO_CALLS = {"open", "load", "save", "savez", "savez_compressed", "loadtxt", "savetxt",
            "genfromtxt", "fromfile", "tofile", "memmap", "read_text", "write_text",
            "read_bytes", "write_bytes"}  # fmt: skip


def imported_roots(tree: ast.AST) -> set[str]:
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "__import__":
            roots.add("__import__")
    return roots


def test_the_engine_has_modules_to_check():
    names = {m.stem for m in MODULES}
    assert {"geometry", "raycast", "grid", "patches", "csqmi", "beams", "reward"} <= names


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.name)
def test_imports_are_numpy_numba_and_the_standard_library(module):
    roots = imported_roots(ast.parse(module.read_text(), filename=str(module)))
    assert not roots & FORBIDDEN, f"{module.name} imports {sorted(roots & FORBIDDEN)}"
    assert not roots & IO_MODULES, f"{module.name} imports I/O modules {sorted(roots & IO_MODULES)}"
    allowed = ALLOWED_THIRD_PARTY | set(sys.stdlib_module_names) | {"server", "__future__"}
    assert roots <= allowed, f"{module.name} imports {sorted(roots - allowed)}"


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.name)
def test_internal_imports_stay_inside_the_engine(module):
    tree = ast.parse(module.read_text(), filename=str(module))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("server"):
            assert node.module.startswith("server.explore"), f"{module.name}: {node.module}"
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("server"):
                    assert alias.name.startswith("server.explore"), f"{module.name}: {alias.name}"


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.name)
def test_no_file_io(module):
    tree = ast.parse(module.read_text(), filename=str(module))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
            assert name not in IO_CALLS, f"{module.name}:{node.lineno} calls {name}()"
        if isinstance(node, ast.Name):
            assert node.id not in {"open", "print", "input"}, f"{module.name}:{node.lineno}"
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            assert node.value.id not in {"os", "pathlib", "io"}, f"{module.name}:{node.lineno}"


def test_the_checker_catches_offenders():
    bad = ast.parse(
        "import logging\nfrom fastapi import APIRouter\nimport numpy as np\n"
        "np.save('x', 1)\nwith open('f') as f: pass\n"
    )
    assert imported_roots(bad) == {"logging", "fastapi", "numpy"}
    calls = {
        getattr(n.func, "attr", getattr(n.func, "id", None))
        for n in ast.walk(bad)
        if isinstance(n, ast.Call)
    }
    assert {"save", "open"} <= calls & IO_CALLS
