"""Panoramas of a mission, their images, the decision log and the mission's streamed archive."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response, StreamingResponse

from server.api.deps import (
    BlobsDep,
    MissionId,
    PanoramaId,
    ServiceDep,
    SessionDep,
    mission_or_404,
)
from server.api.errors import error_responses
from server.api.schemas import DecisionPublic, PanoramaPublic, binary_response
from server.missions.export import mission_archive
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
def list_panoramas(mission_id: MissionId, session: SessionDep) -> list[PanoramaPublic]:
    """Every stored panorama, in the order they were acknowledged."""
    return _by_robot_name(session, mission_id, crud.list_panoramas, PanoramaPublic)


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
def archive(mission_id: MissionId, service: ServiceDep) -> StreamingResponse:
    stream = mission_archive(service, mission_id)
    return StreamingResponse(
        stream,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="mission-{mission_id}.zip"'},
    )


@of_mission.get(
    "/decisions", response_model=list[DecisionPublic], response_model_exclude_unset=True
)
def list_decisions(mission_id: MissionId, session: SessionDep) -> list[DecisionPublic]:
    """Every planner decision record (SPEC 1.3), oldest first."""
    return _by_robot_name(session, mission_id, crud.list_decisions, DecisionPublic)


router.include_router(of_mission)
