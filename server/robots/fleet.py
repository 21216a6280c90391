"""The server's end of robot connections: one RobotLink per WebSocket, with its state."""

from __future__ import annotations

import asyncio
import contextlib
from enum import StrEnum

from starlette.websockets import WebSocket, WebSocketState

from server.robots import protocol


class LinkState(StrEnum):
    HANDSHAKE = "handshake"
    ACTIVE = "active"
    CLOSED = "closed"


class RobotLink:
    """A robot's live connection. Sends never raise: a failed send closes the link.

    control_bytes counts everything but image payloads, for the protocol's overhead figure.
    """

    def __init__(self, websocket: WebSocket):
        self.websocket = websocket
        self.state = LinkState.HANDSHAKE
        self.control_bytes = 0
        self._send_lock = asyncio.Lock()

    @property
    def open(self) -> bool:
        return self.state is not LinkState.CLOSED

    def activate(self) -> None:
        if self.state is not LinkState.HANDSHAKE:
            raise RuntimeError(f"link is {self.state}: only a handshaking link can activate")
        self.state = LinkState.ACTIVE

    async def send(self, message) -> bool:
        text = protocol.encode_text(message)
        return await self._send(text=text, control=len(text))

    async def send_bytes(self, data: bytes, control: int | None = None) -> bool:
        return await self._send(data=data, control=len(data) if control is None else control)

    async def _send(self, text=None, data=None, control=0) -> bool:
        if not self.open:
            return False
        try:
            async with self._send_lock:
                if text is not None:
                    await self.websocket.send_text(text)
                else:
                    await self.websocket.send_bytes(data)
            self.control_bytes += control
            return True
        except Exception:
            self.state = LinkState.CLOSED
            return False

    async def close(self, code: int, reason: str = "") -> None:
        if self.state is LinkState.CLOSED:
            return
        self.state = LinkState.CLOSED
        if self.websocket.application_state is WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await self.websocket.close(code, reason[:120])
