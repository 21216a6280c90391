"""Panoramas of a mission, their images, and the mission's streamed archive."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response, StreamingResponse

from server.api.deps import BlobsDep, ServiceDep, SessionDep, mission_or_404
from server.missions.export import mission_archive
from server.storage import crud
from server.storage.models import Panorama

router = APIRouter(prefix="/api", tags=["panoramas"])


@router.get("/missions/{mission_id}/panoramas")
def list_panoramas(mission_id: int, session: SessionDep) -> list[dict]:
    mission = mission_or_404(session, mission_id)
    names = {r.id: r.name for r in mission.robots}
    return [
        {
            "id": p.id,
            "robot": names[p.robot_id],
            "index": p.index,
            "x": p.x,
            "y": p.y,
            "yaw": p.yaw,
            "time": p.t,
            "width": p.width,
            "height": p.height,
            "color_url": f"/api/panoramas/{p.id}/color.png",
            "depth_url": f"/api/panoramas/{p.id}/depth.png",
        }
        for p in crud.list_panoramas(session, mission_id=mission_id)
    ]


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


@router.get("/panoramas/{panorama_id}/color.png")
def color_png(panorama_id: int, session: SessionDep, blobs: BlobsDep) -> Response:
    return _image(panorama_id, session, blobs, "color")


@router.get("/panoramas/{panorama_id}/depth.png")
def depth_png(panorama_id: int, session: SessionDep, blobs: BlobsDep) -> Response:
    return _image(panorama_id, session, blobs, "depth")


@router.get("/missions/{mission_id}/archive")
def archive(mission_id: int, service: ServiceDep) -> StreamingResponse:
    stream = mission_archive(service, mission_id)
    return StreamingResponse(
        stream,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="mission-{mission_id}.zip"'},
    )


@router.get("/missions/{mission_id}/decisions")
def list_decisions(mission_id: int, session: SessionDep) -> list[dict]:
    """Every planner decision record (SPEC 1.3), oldest first."""
    mission = mission_or_404(session, mission_id)
    names = {r.id: r.name for r in mission.robots}
    return [
        {
            **d.record,
            "id": d.id,
            "robot": names[d.robot_id],
            "robot_index": d.record.get("robot"),
            "time": d.created_at.isoformat(),
        }
        for d in crud.list_decisions(session, mission_id=mission_id)
    ]
