"""Uploaded ROS maps (POST /api/maps) and the worlds missions can use (GET /api/worlds)."""

from __future__ import annotations

import re
import threading
from typing import Annotated

from fastapi import APIRouter, File, Form, HTTPException, Request, UploadFile
from sqlalchemy.exc import IntegrityError
from starlette.concurrency import run_in_threadpool

from server.api.deps import BlobsDep, ServiceDep, SessionDep, SettingsDep
from server.api.errors import error_responses
from server.api.schemas import (
    COORDINATE_MAX_M,
    NAME_PATTERN,
    BuiltinWorldPublic,
    UploadedWorldPublic,
    WorldPublic,
)
from server.missions.worlds_catalog import WorldInfo
from server.storage import crud
from server.storage.models import UploadedMap
from server.worlds.build import world_from_map
from server.worlds.builtin import BUILTIN_WORLDS
from server.worlds.errors import WorldError
from server.worlds.rosmap import MapTooLargeError, map_from_bytes

router = APIRouter(prefix="/api", tags=["worlds"])
_ONE_MAP_AT_A_TIME = threading.Lock()
"""A 25 M-cell map needs a few hundred MB while it is read: uploads are read one at a time,
so memory does not grow with the number of simultaneous uploads."""


async def _read_limited(upload: UploadFile, limit: int, what: str) -> bytes:
    data = await upload.read(limit + 1)
    if len(data) > limit:
        raise HTTPException(413, f"{what} is larger than the {limit} byte limit")
    return data


@router.post(
    "/maps",
    status_code=201,
    response_model=UploadedWorldPublic,
    responses=error_responses(409, 413, 422),
)
async def upload_map(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    blobs: BlobsDep,
    service: ServiceDep,
    name: Annotated[str, Form()],
    yaml: Annotated[UploadFile, File()],
    image: Annotated[UploadFile, File()],
) -> UploadedWorldPublic:
    """A ROS map_server map (YAML and PGM/PNG image) becomes a world called `name`.

    Reading a large map takes seconds of CPU, so it runs in a worker thread: the server
    keeps answering meanwhile.
    """
    limit = settings.max_map_upload_bytes
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit + 64 * 1024:
        raise HTTPException(413, f"map upload of {declared} bytes exceeds the {limit} byte limit")
    if not re.match(NAME_PATTERN, name):
        raise HTTPException(422, "name: use 1-64 letters, digits, '_', '-' or '.'")
    if name in BUILTIN_WORLDS or await run_in_threadpool(_map_exists, session, name):
        raise HTTPException(409, f"a world named '{name}' already exists")
    yaml_bytes = await _read_limited(yaml, 256 * 1024, "the map YAML")
    image_bytes = await _read_limited(image, limit, "the map image")
    try:
        yaml_text = yaml_bytes.decode("utf-8")
    except UnicodeDecodeError:
        raise HTTPException(422, "the map YAML is not UTF-8 text") from None
    world, info = await run_in_threadpool(
        _world_of_upload, name, yaml_text, image_bytes, settings.max_map_cells
    )
    row_id = await run_in_threadpool(
        _store_upload, session, blobs, name, yaml_text, image_bytes, info
    )
    service.catalog.put(name, world)
    return UploadedWorldPublic.from_world(name, info, id=row_id)


def _map_exists(session, name: str) -> bool:
    return crud.get_uploaded_map(session, name=name) is not None


def _world_of_upload(name: str, yaml_text: str, image_bytes: bytes, max_cells: int):
    """(world, its WorldInfo) of an uploaded map, or the HTTP error that refuses it.

    Blocking (seconds for a large map). An image whose header declares more than max_cells
    pixels is refused before it is decoded.
    """
    with _ONE_MAP_AT_A_TIME:
        return _world_of_map(name, yaml_text, image_bytes, max_cells)


def _world_of_map(name: str, yaml_text: str, image_bytes: bytes, max_cells: int):
    try:
        occupancy_map = map_from_bytes(name, yaml_text, image_bytes, max_cells=max_cells)
        _check_usable(name, occupancy_map)
        world = world_from_map(occupancy_map)
    except MapTooLargeError as exc:
        raise HTTPException(413, f"{exc} (the server's VANTAGE_MAX_MAP_CELLS)") from None
    except WorldError as exc:
        raise HTTPException(422, str(exc)) from None
    except (ValueError, OSError) as exc:
        raise HTTPException(422, f"cannot read the map: {exc}") from None
    return world, WorldInfo.of(world)


def _check_usable(name: str, occupancy_map) -> None:
    """422 unless robots could stand somewhere and every cell has a requestable position."""
    if not occupancy_map.free.any():
        raise HTTPException(422, f"map '{name}' has no free cells: robots could not stand anywhere")
    g = occupancy_map.geometry
    far_x = max(abs(g.origin_x_m), abs(g.origin_x_m + g.cols * g.resolution_m))
    far_y = max(abs(g.origin_y_m), abs(g.origin_y_m + g.rows * g.resolution_m))
    if not max(far_x, far_y) <= COORDINATE_MAX_M:
        raise HTTPException(
            422,
            f"map '{name}' reaches {max(far_x, far_y):.3g} m from the map frame's origin; "
            f"its origin and resolution must keep it within {COORDINATE_MAX_M:.0e} m",
        )


def _store_upload(session, blobs, name: str, yaml_text: str, image_bytes: bytes, info):
    """The uploaded map's row id, its image stored first; 409 if the name was just taken."""
    row = UploadedMap(
        name=name,
        yaml_text=yaml_text,
        image_sha256=blobs.put(image_bytes),
        rows=info.geometry.rows,
        cols=info.geometry.cols,
        resolution_m=info.geometry.resolution_m,
        info=info.to_json(),
    )
    session.add(row)
    try:
        session.commit()
    except IntegrityError:  # another upload of the same name committed first
        session.rollback()
        raise HTTPException(409, f"a world named '{name}' already exists") from None
    return row.id


@router.get("/worlds", response_model=list[WorldPublic])
def list_worlds(session: SessionDep, service: ServiceDep) -> list[WorldPublic]:
    """The built-in worlds, then the uploaded maps, with their geometry and default starts."""
    catalog = service.catalog
    builtin = [BuiltinWorldPublic.from_world(n, catalog.info(n)) for n in catalog.names()]
    uploaded = [
        UploadedWorldPublic.from_world(row.name, catalog.info(row.name), id=row.id)
        for row in crud.list_uploaded_maps(session)
    ]
    return [*builtin, *uploaded]
