"""The 3D view through the API's own origin and key: viser's page and socket under /viewer/.

viser listens on the loopback only and has no authentication; this proxy is its only door.
A frame at /viewer/missions/<id>/ gets viser's page (its client is one HTML file), and that
page's socket, which viser's client opens at its own URL without the trailing slash, is
relayed from /viewer/missions/<id> to viser's /missions/<id> with the viewer's process
token, so the view binds to mission <id> (server/viewer/scene.py). The key is checked as for
the API: the header, the console's cookie, or ?access_token=; without it a page is a 401
and a socket closes with 4401 before anything of a mission is sent.
"""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import logging

import httpx
import websockets
from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import Response
from starlette.websockets import WebSocketDisconnect

from server.api.deps import (
    CLOSE_UNAUTHORIZED,
    MissionId,
    ServiceDep,
    request_key_ok,
    unauthorized,
    websocket_key_ok,
)

log = logging.getLogger("vantage.api")
router = APIRouter(prefix="/viewer", tags=["viewer"], include_in_schema=False)
PASSED_HEADERS = ("content-type", "content-encoding", "content-length", "cache-control")
EMBED_STYLE = (
    '<style id="vantage-embed">'
    # viser's notices (e.g. "Software WebGL rendering detected") as one-line titles: their
    # text covered a quarter of the console's frame. Mantine's static class names.
    ".mantine-Notification-description{display:none}"
    ".mantine-Notifications-root{width:16em!important;font-size:0.85em}"
    "</style>"
)
"""Added to viser's page in the console's frame; the rest of the page is viser's own."""
_embedded_page: dict[str, bytes] = {}
"""viser's page with EMBED_STYLE, plain and gzipped, built once (the page is static)."""


def _viewer(app):
    viewer = getattr(app.state, "viewer", None)
    if viewer is None:
        raise HTTPException(404, "the 3D view is off on this server (VANTAGE_ENABLE_VISER=0)")
    return viewer


async def _page(request: Request, asset: str) -> Response:
    """viser's file `asset` (its page by default), bytes and encoding as viser sent them."""
    if not request_key_ok(request, query_allowed=True):
        raise unauthorized()
    viewer = _viewer(request.app)
    url = f"http://127.0.0.1:{viewer.port}/{asset}"
    headers = {"Accept-Encoding": request.headers.get("accept-encoding", "identity")}
    # Raw bytes, so viser's gzip reaches the browser as is (the page is 0.8 MB, 0.25 MB
    # compressed) and the headers still describe the body.
    async with (
        httpx.AsyncClient(timeout=10) as client,
        client.stream("GET", url, headers=headers) as upstream,
    ):
        body = b"".join([chunk async for chunk in upstream.aiter_raw()])
    passed = {k: v for k, v in upstream.headers.items() if k.lower() in PASSED_HEADERS}
    passed["content-length"] = str(len(body))
    passed.setdefault("cache-control", "no-cache")
    return Response(body, status_code=upstream.status_code, headers=passed)


async def _embedded(request: Request) -> Response:
    if not _embedded_page:
        viewer = _viewer(request.app)
        async with httpx.AsyncClient(timeout=10) as client:
            upstream = await client.get(f"http://127.0.0.1:{viewer.port}/")
        upstream.raise_for_status()
        html = upstream.text.replace("</head>", EMBED_STYLE + "</head>", 1).encode()
        _embedded_page.update(plain=html, gzip=gzip.compress(html, 6))
    headers = {"content-type": "text/html; charset=utf-8", "cache-control": "no-cache"}
    if "gzip" in request.headers.get("accept-encoding", ""):
        headers["content-encoding"] = "gzip"
        return Response(_embedded_page["gzip"], headers=headers)
    return Response(_embedded_page["plain"], headers=headers)


@router.get("/missions/{mission_id}/")
async def mission_page(mission_id: MissionId, request: Request, service: ServiceDep) -> Response:
    """The 3D view of one mission (embedded by the console's "3D view" tab)."""
    if not request_key_ok(request, query_allowed=True):
        raise unauthorized()
    await asyncio.to_thread(service.status, mission_id)  # 404 for an unknown mission
    return await _embedded(request)


@router.get("/missions/{mission_id}/{asset:path}")
async def mission_asset(mission_id: MissionId, asset: str, request: Request) -> Response:
    return await _page(request, asset)


@router.get("/")
async def any_mission_page(request: Request) -> Response:
    """The 3D view with a mission selector (the newest mission first)."""
    return await _page(request, "")


async def _relay(websocket: WebSocket, upstream_path: str) -> None:
    if not websocket_key_ok(websocket):
        await websocket.accept()
        await websocket.close(CLOSE_UNAUTHORIZED, "missing or wrong API key")
        return
    viewer = getattr(websocket.app.state, "viewer", None)
    if viewer is None:
        await websocket.close(1011, "the 3D view is off")
        return
    offered = [
        p.strip() for p in websocket.headers.get("sec-websocket-protocol", "").split(",") if p
    ]
    url = f"ws://127.0.0.1:{viewer.port}{upstream_path}?token={viewer.token}"
    try:
        upstream = await websockets.connect(
            url, subprotocols=offered or None, max_size=None, compression=None
        )
    except (OSError, websockets.InvalidHandshake) as exc:
        log.warning("viewer proxy: cannot reach viser: %s", exc)
        await websocket.close(1011, "the 3D view is not reachable")
        return
    await websocket.accept(subprotocol=upstream.subprotocol)

    async def to_viser() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            await upstream.send(data if data is not None else message.get("text", ""))

    async def to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await websocket.send_bytes(data)
            else:
                await websocket.send_text(data)

    tasks = [asyncio.create_task(to_viser()), asyncio.create_task(to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await upstream.close()
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await websocket.close()


@router.websocket("/missions/{mission_id}")
async def mission_socket(websocket: WebSocket, mission_id: int) -> None:
    """viser's socket for the frame of mission `mission_id`."""
    await _relay(websocket, f"/missions/{mission_id}")


@router.websocket("")
async def any_mission_socket(websocket: WebSocket) -> None:
    await _relay(websocket, "/")
