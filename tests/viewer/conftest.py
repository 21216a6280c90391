"""An in-process `vantage serve` (real uvicorn and viser on free ports) whose viewer the
tests inspect through viser's Python API."""

from __future__ import annotations

import sys
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))  # live_server helpers

from server.api.inprocess import InProcessServer


@pytest.fixture(scope="module")
def live(tmp_path_factory) -> InProcessServer:
    server = InProcessServer(tmp_path_factory.mktemp("viewer")).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def client(live):
    with httpx.Client(base_url=live.url, timeout=30) as c:
        yield c
