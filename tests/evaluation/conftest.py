"""Shared fixtures of the evaluation tests."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session")
def example():
    """Load a script of examples/ as a module: example("03_compare_settings.py")."""

    def load(filename: str):
        spec = importlib.util.spec_from_file_location(Path(filename).stem, EXAMPLES / filename)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load


@pytest.fixture(scope="session")
def quick_benchmark(tmp_path_factory) -> Path:
    """A `vantage benchmark --quick` folder (hallway, one seed, at most 24 panoramas), made
    once for the example scripts that read a benchmark folder."""
    folder = tmp_path_factory.mktemp("quick") / "bench"
    vantage = Path(sys.executable).with_name("vantage")
    subprocess.run(
        [str(vantage), "benchmark", "--quick", "--quiet", "--out", str(folder)],
        check=True, cwd=ROOT, capture_output=True,
    )  # fmt: skip
    return folder
