"""Fixtures: a real `vantage serve` subprocess per module, or per test with start_server,
on each database backend (SQLite, and a real PostgreSQL server: tests/conftest.py)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from live_server import ServerProcess

BACKENDS = ("sqlite", "postgresql")


@pytest.fixture(scope="module", params=BACKENDS)
def backend(request) -> str:
    """Every API test module runs once per database."""
    return request.param


def _database_for(request, backend: str) -> str | None:
    """None for SQLite (the server's default file in its data dir), else a new database."""
    return None if backend == "sqlite" else request.getfixturevalue("postgres").new_database()


@pytest.fixture
def start_server(request, tmp_path, backend):
    servers: list[ServerProcess] = []
    databases: dict[Path, str | None] = {}  # a restart on the same data dir: same database

    def start(env: dict | None = None, data_dir: Path | None = None) -> ServerProcess:
        data_dir = data_dir or tmp_path / "data"
        if data_dir not in databases:
            databases[data_dir] = _database_for(request, backend)
        server = ServerProcess(data_dir, env, databases[data_dir]).start()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()


@pytest.fixture(scope="module")
def server(request, tmp_path_factory, backend) -> ServerProcess:
    """One server per test module (start-up imports the engine: a few seconds)."""
    data_dir = tmp_path_factory.mktemp("server")
    server = ServerProcess(data_dir, database_url=_database_for(request, backend)).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as c:
        yield c
