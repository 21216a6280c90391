"""Dependencies the routes share: the database session, the services, the API key check.

The ones that only read memory are `async def`: FastAPI runs a plain `def` dependency in a
worker thread, and under load each of those hops costs a wait for a thread and the GIL.
"""

from __future__ import annotations

import hmac
from collections.abc import AsyncIterator, Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request, WebSocket
from fastapi.responses import JSONResponse
from sqlalchemy.orm import Session

from server.api.schemas import ID_MAX
from server.missions.service import MissionService
from server.robots.protocol import CLOSE_UNAUTHORIZED
from server.settings import Settings
from server.storage import crud
from server.storage.blobs import BlobStore
from server.storage.models import Mission


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


async def get_read_session(request: Request) -> AsyncIterator[Session]:
    """A session for a GET route that only reads: each statement runs on its own (no BEGIN
    and no ROLLBACK round trips; PostgreSQL's READ COMMITTED gives each statement its own
    snapshot in a transaction too). Opening and closing it does no I/O, so it is made on
    the event loop, and the route's queries run in the route's one worker thread."""
    with request.app.state.read_sessions() as session:
        yield session


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_service(request: Request) -> MissionService:
    return request.app.state.service


async def get_blobs(request: Request) -> BlobStore:
    return request.app.state.blobs


SessionDep = Annotated[Session, Depends(get_session)]
ReadSessionDep = Annotated[Session, Depends(get_read_session)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
ServiceDep = Annotated[MissionService, Depends(get_service)]
BlobsDep = Annotated[BlobStore, Depends(get_blobs)]

# Path ids are bounded like the database's integers, so an absurd id is a 422, not an
# overflow deep in the driver.
MissionId = Annotated[int, Path(ge=1, le=ID_MAX, description="The mission's id")]
PanoramaId = Annotated[int, Path(ge=1, le=ID_MAX, description="The panorama's id")]


KEY_COOKIE = "vantage_key"
"""The cookie the console's key dialog sets (POST /api/session): HttpOnly, SameSite=Strict."""
OPEN_ROUTES = frozenset({("GET", "/api/health"), ("POST", "/api/session")})
"""The /api requests that need no key: the health check, and the login that sets the cookie."""


def key_matches(
    settings: Settings,
    authorization: str | None,
    query_key: str | None,
    cookie_key: str | None = None,
) -> bool:
    """True without a configured key, or with `Bearer <key>`, the ?access_token= key or the
    key cookie."""
    if not settings.api_key:
        return True
    expected = settings.api_key.encode()
    given = []
    if authorization and authorization.lower().startswith("bearer "):
        given.append(authorization[7:].strip())
    given += [k for k in (query_key, cookie_key) if k]
    return any(hmac.compare_digest(k.encode(), expected) for k in given)


def request_key_ok(request: Request | WebSocket, *, query_allowed: bool) -> bool:
    """The request's key: its header, its cookie, and (reads, sockets) ?access_token=."""
    query_key = request.query_params.get("access_token") if query_allowed else None
    return key_matches(
        request.app.state.settings,
        request.headers.get("authorization"),
        query_key,
        request.cookies.get(KEY_COOKIE),
    )


def unauthorized() -> HTTPException:
    return HTTPException(
        401,
        "missing or wrong API key: send 'Authorization: Bearer <key>'",
        headers={"WWW-Authenticate": "Bearer"},
    )


async def require_api_key(request: Request) -> None:
    """The key as a header or the console's cookie; reads (GET) also take ?access_token=,
    so that a plain link or <img> can fetch archives and images."""
    if not request_key_ok(request, query_allowed=request.method in ("GET", "HEAD")):
        raise unauthorized()


class KeyGate:
    """ASGI middleware: an /api request without the key is a 401 before its route runs, so
    nothing of its body is read or parsed (malformed JSON without a key is a 401, not a 422).

    The routes keep `require_api_key` too (it documents the 401 in OpenAPI); WebSockets and
    /viewer/ check the key themselves (close 4401, 401).
    """

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        path = scope.get("path", "")
        guarded = scope["type"] == "http" and path.startswith("/api/")
        if guarded and (scope.get("method"), path) not in OPEN_ROUTES:
            request = Request(scope)
            if not request_key_ok(request, query_allowed=request.method in ("GET", "HEAD")):
                exc = unauthorized()
                response = JSONResponse({"detail": exc.detail}, 401, headers=exc.headers)
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


def websocket_key_ok(websocket: WebSocket) -> bool:
    return request_key_ok(websocket, query_allowed=True)


def mission_or_404(session: Session, mission_id: int) -> Mission:
    """The mission, its robots loaded with it; 404 if there is none."""
    mission = crud.mission_with_robots(session, mission_id=mission_id)
    if mission is None:
        raise HTTPException(404, f"no mission {mission_id}")
    return mission


async def accept_with_key(websocket: WebSocket) -> bool:
    """Accept a socket, then close it with 4401 unless it carries the API key."""
    await websocket.accept()
    if websocket_key_ok(websocket):
        return True
    await websocket.close(CLOSE_UNAUTHORIZED, "missing or wrong API key")
    return False
