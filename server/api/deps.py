"""Dependencies the routes share: the database session, the services, the API key check."""

from __future__ import annotations

import hmac
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request, WebSocket
from sqlalchemy.orm import Session

from server.api.schemas import ID_MAX
from server.missions.service import MissionService
from server.settings import Settings
from server.storage import crud
from server.storage.blobs import BlobStore
from server.storage.models import Mission

CLOSE_UNAUTHORIZED = 4401
"""WebSocket close code for a missing or wrong API key."""


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_service(request: Request) -> MissionService:
    return request.app.state.service


def get_blobs(request: Request) -> BlobStore:
    return request.app.state.blobs


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
ServiceDep = Annotated[MissionService, Depends(get_service)]
BlobsDep = Annotated[BlobStore, Depends(get_blobs)]

# Path ids are bounded like the database's integers, so an absurd id is a 422, not an
# overflow deep in the driver.
MissionId = Annotated[int, Path(ge=1, le=ID_MAX, description="The mission's id")]
PanoramaId = Annotated[int, Path(ge=1, le=ID_MAX, description="The panorama's id")]


def key_matches(settings: Settings, authorization: str | None, query_key: str | None) -> bool:
    """True without a configured key, or with `Bearer <key>` (or the ?access_token= key)."""
    if not settings.api_key:
        return True
    given = None
    if authorization and authorization.lower().startswith("bearer "):
        given = authorization[7:].strip()
    given = given or query_key
    return given is not None and hmac.compare_digest(given.encode(), settings.api_key.encode())


def require_api_key(request: Request) -> None:
    """The key as a header; reads (GET) also take ?access_token=, so that a plain link or
    <img> in the console can fetch archives and images."""
    query_key = request.query_params.get("access_token") if request.method == "GET" else None
    if not key_matches(request.app.state.settings, request.headers.get("authorization"), query_key):
        raise HTTPException(
            401,
            "missing or wrong API key: send 'Authorization: Bearer <key>'",
            headers={"WWW-Authenticate": "Bearer"},
        )


def websocket_key_ok(websocket: WebSocket) -> bool:
    return key_matches(
        websocket.app.state.settings,
        websocket.headers.get("authorization"),
        websocket.query_params.get("access_token"),
    )


def mission_or_404(session: Session, mission_id: int) -> Mission:
    mission = crud.get_mission(session, mission_id=mission_id)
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
