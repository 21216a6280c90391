"""Panoramas of a mission, their images, the decision log and the mission's streamed archive."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import FileResponse, Response, StreamingResponse

from server.api.deps import (
    BlobsDep,
    MissionId,
    PanoramaId,
    ReadSessionDep,
    ServiceDep,
    SessionDep,
    mission_or_404,
)
from server.api.errors import error_responses
from server.api.schemas import DecisionPublic, PanoramaPublic, binary_response
from server.missions.export import export_path, mission_archive
from server.missions.formats.files import parse_include
from server.storage import crud
from server.storage.models import Panorama

router = APIRouter(prefix="/api", tags=["panoramas"])
of_mission = APIRouter(prefix="/missions/{mission_id}", responses=error_responses(404, 422))
"""The routes under one mission (included into `router` at the end)."""
PNG = {
    **binary_response("image/png", "The PNG (SPEC 3), cached for a year: it never changes"),
    **error_responses(404, 422),
}


def _by_robot_name(session, mission_id: int, rows_of, public) -> list:
    """A mission's rows (crud's `rows_of`) as `public` bodies naming their robots; 404 for
    an unknown mission."""
    names = {r.id: r.name for r in mission_or_404(session, mission_id).robots}
    return [
        public.from_row(row, names[row.robot_id]) for row in rows_of(session, mission_id=mission_id)
    ]


@of_mission.get("/panoramas", response_model=list[PanoramaPublic])
def list_panoramas(mission_id: MissionId, session: ReadSessionDep) -> list[PanoramaPublic]:
    """Every stored panorama, in the order they were acknowledged."""
    return _by_robot_name(session, mission_id, _panorama_rows, PanoramaPublic)


def _panorama_rows(session, *, mission_id: int) -> list[Panorama]:
    return crud.list_panoramas(session, mission_id=mission_id, scans=False)


def _image(panorama_id: int, session, blobs, which: str) -> Response:
    p = session.get(Panorama, panorama_id)
    if p is None:
        raise HTTPException(404, f"no panorama {panorama_id}")
    digest = p.color_sha256 if which == "color" else p.depth_sha256
    return Response(
        blobs.get(digest),
        media_type="image/png",
        headers={"ETag": f'"{digest}"', "Cache-Control": "max-age=31536000"},
    )


@router.get("/panoramas/{panorama_id}/color.png", response_class=Response, responses=PNG)
def color_png(panorama_id: PanoramaId, session: SessionDep, blobs: BlobsDep) -> Response:
    """8-bit RGB, W x H."""
    return _image(panorama_id, session, blobs, "color")


@router.get("/panoramas/{panorama_id}/depth.png", response_class=Response, responses=PNG)
def depth_png(panorama_id: PanoramaId, session: SessionDep, blobs: BlobsDep) -> Response:
    """16-bit range along each pixel's ray, millimetres, 0 = no return."""
    return _image(panorama_id, session, blobs, "depth")


@of_mission.get(
    "/archive",
    response_class=StreamingResponse,
    responses=binary_response("application/zip", "The mission's zip, streamed (docs/storage.md)"),
)
def archive(
    mission_id: MissionId,
    service: ServiceDep,
    include: Annotated[
        str | None,
        Query(description="Extras, comma-separated: `mcap` (mission.mcap), `e57` (mission.e57)"),
    ] = None,
) -> StreamingResponse:
    try:
        extras = parse_include(include)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    stream = mission_archive(service, mission_id, include=extras)
    return StreamingResponse(
        stream,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="mission-{mission_id}.zip"'},
    )


def _export(service, mission_id: int, kind: str, media_type: str) -> FileResponse:
    path = export_path(service, mission_id, kind)
    return FileResponse(path, media_type=media_type, filename=f"mission-{mission_id}.{kind}")


@of_mission.get(
    "/mission.mcap",
    response_class=FileResponse,
    responses=binary_response("application/octet-stream", "ROS 2 bag (docs/formats.md)"),
)
def mission_mcap(mission_id: MissionId, service: ServiceDep) -> FileResponse:
    """The mission as a ROS 2 bag in MCAP (built once per panorama count, then cached)."""
    return _export(service, mission_id, "mcap", "application/octet-stream")


@of_mission.get(
    "/mission.e57",
    response_class=FileResponse,
    responses=binary_response("application/octet-stream", "ASTM E57 (docs/formats.md)"),
)
def mission_e57(mission_id: MissionId, service: ServiceDep) -> FileResponse:
    """The mission as E57: a scan and a cylindrical image per panorama (cached likewise)."""
    return _export(service, mission_id, "e57", "application/octet-stream")


@of_mission.get(
    "/decisions", response_model=list[DecisionPublic], response_model_exclude_unset=True
)
def list_decisions(mission_id: MissionId, session: ReadSessionDep) -> list[DecisionPublic]:
    """Every planner decision record (SPEC 1.3), oldest first."""
    return _by_robot_name(session, mission_id, crud.list_decisions, DecisionPublic)


router.include_router(of_mission)
