"""Shared fixtures of the evaluation tests."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[2] / "examples"


@pytest.fixture(scope="session")
def example():
    """Load a script of examples/ as a module: example("03_compare_settings.py")."""

    def load(filename: str):
        spec = importlib.util.spec_from_file_location(Path(filename).stem, EXAMPLES / filename)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
