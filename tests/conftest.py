"""Session fixtures: the engine's kernels compiled before any test, and a real PostgreSQL
server for the storage and API tests."""

from __future__ import annotations

import os
import subprocess

import pytest

from server.bench.postgres import LocalPostgres, PostgresUnavailableError

BACKENDS = ("sqlite", "postgresql")
"""The databases the storage and API tests run on (SQLite: the embedded default)."""


COMPILED_FLAG = "VANTAGE_TEST_KERNELS_COMPILED"
"""Set once the kernels are in the on-disk cache; xdist's workers inherit it."""


def compile_kernels() -> None:
    """Compile the numba kernels a mission uses, once. They are cached on disk (cache=True),
    so the servers the API tests start load them rather than compile them inside their
    first mission's time limit: in a fresh clone on a busy machine that compile took longer
    than a test's 90 s wait for a two-panorama mission."""
    if os.environ.get(COMPILED_FLAG) == "1":
        return
    from server.missions.quality_map import PoorWalls, compute_quality
    from server.missions.simulation import SimOptions, SimulatedMission
    from server.worlds.world import load_world

    lab = load_world("lab")
    for planner in ("frontier", "angle"):
        options = SimOptions(planner=planner, max_panoramas=3, panorama_width=128)
        result = SimulatedMission(lab, options).run()
    xy = [(c.x, c.y) for c in result.captures]
    compute_quality(0, result.team_grid, xy)
    PoorWalls.of(result.team_grid, xy[:1]).lifted(xy).gains(xy)
    os.environ[COMPILED_FLAG] = "1"


def pytest_sessionstart(session):
    """Under xdist, compile in the controller before the workers start: three workers
    compiling the same kernels at once on two cores cost each of them 70-80 s of a cold
    start."""
    if not hasattr(session.config, "workerinput") and session.config.getoption(
        "numprocesses", None
    ):
        compile_kernels()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """The kernels compiled before the first test (in this process unless the controller
    did it)."""
    compile_kernels()


@pytest.fixture(scope="session")
def postgres():
    """A throwaway PostgreSQL cluster for the whole session (about 2 s to start). In CI
    (CI=true) a missing server fails the tests that need it; elsewhere they are skipped."""
    try:
        cluster = LocalPostgres().start()
    except (PostgresUnavailableError, OSError, subprocess.TimeoutExpired) as exc:
        if os.environ.get("CI") == "true":
            pytest.fail(f"PostgreSQL is required in CI and did not start: {exc}")
        pytest.skip(f"no PostgreSQL server here ({exc}); CI installs one (.ci/run)")
    yield cluster
    cluster.stop()


@pytest.fixture(params=BACKENDS)
def database_url(request, tmp_path) -> str:
    """An empty database on each backend: a SQLite file, or a new PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'v.sqlite3'}"
    return request.getfixturevalue("postgres").new_database()
