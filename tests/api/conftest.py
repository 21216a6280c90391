"""Fixtures: a real `vantage serve` subprocess per module, or per test with start_server."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from live_server import ServerProcess


@pytest.fixture
def start_server(tmp_path):
    servers: list[ServerProcess] = []

    def start(env: dict | None = None, data_dir: Path | None = None) -> ServerProcess:
        server = ServerProcess(data_dir or tmp_path / "data", env).start()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()


@pytest.fixture(scope="module")
def server(tmp_path_factory) -> ServerProcess:
    """One server per test module (start-up imports the engine: a few seconds)."""
    server = ServerProcess(tmp_path_factory.mktemp("server")).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as c:
        yield c
