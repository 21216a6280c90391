"""An in-process `vantage serve` (real uvicorn and viser on free ports), and a real viser
wire client that opens a mission's 3D view through the API's /viewer/ proxy."""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from pathlib import Path

import httpx
import msgspec.msgpack
import pytest
import viser
import zstandard
from viser._messages import ViewerCameraMessage
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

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


class ViewerClient:
    """What viser's browser client does on the wire: open the socket at the frame's URL,
    report a camera (viser counts a client as connected from its first camera message),
    then read the scene. `messages`: (type, name, visible) of every message received."""

    def __init__(self, port: int, path: str, headers: dict | None = None):
        self.messages: list[tuple] = []
        self.closed_code: int | None = None
        self._decompress = zstandard.ZstdDecompressor()
        self.ws = connect(
            f"ws://127.0.0.1:{port}{path}",
            subprotocols=[f"viser-v{viser.__version__}"],
            additional_headers=headers or {},
            max_size=None,
        )
        camera = ViewerCameraMessage(
            (1.0, 0.0, 0.0, 0.0), (0.0, -5.0, 5.0), 1.0, 0.01, 100.0, 480, 640,
            (0.0, 0.0, 0.0), (0.0, 0.0, 1.0),
        )  # fmt: skip
        with contextlib.suppress(ConnectionClosed):  # refused: the reader records the code
            self.ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            for raw in self.ws:
                size = int.from_bytes(raw[8:16], "little")
                inner = self._decompress.decompress(raw[16 : 16 + size])
                for m in msgspec.msgpack.decode(inner)["messages"]:
                    self.messages.append((m["type"], m.get("name"), m.get("visible")))
        except ConnectionClosed as exc:
            self.closed_code = exc.rcvd.code if exc.rcvd else None

    def names(self, kind: str) -> list[str]:
        return [name for k, name, _ in list(self.messages) if k == kind]

    def settle(self, seconds: float = 1.0) -> None:
        """Wait until nothing has arrived for `seconds`."""
        count = -1
        while count != len(self.messages):
            count = len(self.messages)
            time.sleep(seconds)

    def close(self) -> None:
        self.ws.close()
        self._reader.join(5)


@pytest.fixture
def open_view(live):
    """open_view(mission_id) -> ViewerClient on /viewer/missions/<id>, closed after the test."""
    opened: list[ViewerClient] = []

    def _open(mission_id: int, server=None, headers=None) -> ViewerClient:
        s = server or live
        before = set(s.viewer.views)
        view = ViewerClient(s.port, f"/viewer/missions/{mission_id}", headers)
        opened.append(view)
        # Until viser calls the viewer's connect hook the newest view is an older test's
        # (closed, not yet dropped): wait for this one, or for the socket's refusal.
        deadline = time.monotonic() + 30
        while set(s.viewer.views) <= before and view.closed_code is None:
            assert time.monotonic() < deadline, f"no view of mission {mission_id} connected"
            time.sleep(0.02)
        return view

    yield _open
    for view in opened:
        view.close()
