"""The server in a thread of the calling process (real uvicorn and viser on free ports), so
a benchmark or a test can reach its viewer through viser's Python API."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import uvicorn

from server.api.app import create_app
from server.settings import Settings


def free_port() -> int:
    """A TCP port on the loopback that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class InProcessServer:
    """The app of `Settings(data_dir, **settings)` served by uvicorn in a daemon thread."""

    def __init__(self, data_dir: Path, **settings):
        self.port = free_port()
        self.settings = Settings(data_dir=data_dir, port=self.port, viser_port=0, **settings)
        self.app = create_app(self.settings)
        self.app.state.port = self.port
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="uvicorn", daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def viewer(self):
        return self.app.state.viewer

    def start(self, timeout_s: float = 30.0) -> InProcessServer:
        self.thread.start()
        deadline = time.monotonic() + timeout_s
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the in-process server did not start")
            time.sleep(0.05)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(30)
