"""Uploaded ROS maps (POST /api/maps) and the worlds missions can use (GET /api/worlds)."""

from __future__ import annotations

import re
from typing import Annotated

from fastapi import APIRouter, File, Form, HTTPException, Request, UploadFile

from server.api.deps import BlobsDep, ServiceDep, SessionDep, SettingsDep
from server.api.errors import error_responses
from server.api.schemas import (
    NAME_PATTERN,
    BuiltinWorldPublic,
    UploadedWorldPublic,
    WorldPublic,
)
from server.storage import crud
from server.storage.models import UploadedMap
from server.worlds.build import world_from_map
from server.worlds.builtin import BUILTIN_WORLDS
from server.worlds.errors import WorldError
from server.worlds.rosmap import map_from_bytes

router = APIRouter(prefix="/api", tags=["worlds"])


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
    name: Annotated[str, Form()],
    yaml: Annotated[UploadFile, File()],
    image: Annotated[UploadFile, File()],
) -> UploadedWorldPublic:
    """A ROS map_server map (YAML and PGM/PNG image) becomes a world called `name`."""
    limit = settings.max_map_upload_bytes
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit + 64 * 1024:
        raise HTTPException(413, f"map upload of {declared} bytes exceeds the {limit} byte limit")
    if not re.match(NAME_PATTERN, name):
        raise HTTPException(422, "name: use 1-64 letters, digits, '_', '-' or '.'")
    if name in BUILTIN_WORLDS or crud.get_uploaded_map(session, name=name):
        raise HTTPException(409, f"a world named '{name}' already exists")
    yaml_bytes = await _read_limited(yaml, 256 * 1024, "the map YAML")
    image_bytes = await _read_limited(image, limit, "the map image")
    try:
        yaml_text = yaml_bytes.decode("utf-8")
    except UnicodeDecodeError:
        raise HTTPException(422, "the map YAML is not UTF-8 text") from None
    try:
        occupancy_map = map_from_bytes(name, yaml_text, image_bytes)
        geometry = occupancy_map.geometry
        if geometry.rows * geometry.cols > settings.max_map_cells:
            raise HTTPException(
                413,
                f"map of {geometry.rows}x{geometry.cols} cells exceeds the "
                f"{settings.max_map_cells} cell limit",
            )
        world = world_from_map(occupancy_map)
    except WorldError as exc:
        raise HTTPException(422, str(exc)) from None
    except (ValueError, OSError) as exc:
        raise HTTPException(422, f"cannot read the map: {exc}") from None
    row = UploadedMap(
        name=name,
        yaml_text=yaml_text,
        image_sha256=blobs.put(image_bytes),
        rows=geometry.rows,
        cols=geometry.cols,
        resolution_m=geometry.resolution_m,
    )
    session.add(row)
    session.commit()
    return UploadedWorldPublic.from_world(name, world, id=row.id)


@router.get("/worlds", response_model=list[WorldPublic])
def list_worlds(session: SessionDep, service: ServiceDep) -> list[WorldPublic]:
    """The built-in worlds, then the uploaded maps, with their geometry and default starts."""
    catalog = service.catalog
    builtin = [BuiltinWorldPublic.from_world(n, catalog.get(n)) for n in catalog.names()]
    uploaded = [
        UploadedWorldPublic.from_world(row.name, catalog.get(row.name), id=row.id)
        for row in crud.list_uploaded_maps(session)
    ]
    return [*builtin, *uploaded]
