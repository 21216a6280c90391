"""Session fixtures shared by the storage and API tests: a real PostgreSQL server."""

from __future__ import annotations

import os
import subprocess

import pytest

from server.bench.postgres import LocalPostgres, PostgresUnavailableError

BACKENDS = ("sqlite", "postgresql")
"""The databases the storage and API tests run on (SQLite: the embedded default)."""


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
