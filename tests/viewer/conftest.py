"""An in-process `vantage serve` (real uvicorn and viser on free ports) whose viewer the
tests can inspect through viser's Python API."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))
from live_server import free_port

from server.api.app import create_app
from server.settings import Settings


class InProcessServer:
    def __init__(self, data_dir: Path):
        self.port = free_port()
        self.settings = Settings(data_dir=data_dir, port=self.port, viser_port=0)
        self.app = create_app(self.settings)
        self.app.state.port = self.port
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def viewer(self):
        return self.app.state.viewer

    def start(self) -> InProcessServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("in-process server did not start")
            time.sleep(0.05)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(30)


@pytest.fixture(scope="module")
def live(tmp_path_factory) -> InProcessServer:
    server = InProcessServer(tmp_path_factory.mktemp("viewer")).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def client(live):
    with httpx.Client(base_url=live.url, timeout=30) as c:
        yield c
