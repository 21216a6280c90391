"""Routes the browser console needs beyond SPEC 2.5 (map previews, reward images, sizes).

Images share one pixel frame (server/viewer/images.py): row 0 at the top, X-Pixel-Metres
metres per pixel from the world's origin; docs/viewer.md has the formulas.
"""

from __future__ import annotations

import asyncio
import threading
import weakref
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import Response
from pydantic import BaseModel

from server.api.deps import MissionId, ServiceDep
from server.api.errors import error_responses
from server.api.schemas import ArchiveSize, binary_response
from server.missions import images
from server.missions.formats.files import parse_include
from server.missions.quality_map import quality_pixels
from server.worlds.errors import WorldError

router = APIRouter(prefix="/api", tags=["console"])


class QualitySummary(BaseModel):
    """The live image-quality map's figures (server/missions/quality_map.py)."""

    mission_id: int
    panoramas: int
    """Panoramas the map holds."""
    threshold_px: float
    """Pixels per 10 cm under which a wall counts as poorly imaged (the paper's 20)."""
    wall_segments: int
    """10 cm segments of known wall (faces of occupied cells next to reachable free ones)."""
    segments_seen: int
    share_seen_under_threshold: float | None
    """Of the seen known-wall segments, the share under the threshold (None: none seen)."""
    share_all_unseen_or_under: float | None
    median_px_seen: float | None

    @classmethod
    def empty(cls, mission_id: int) -> QualitySummary:
        return cls(
            mission_id=mission_id, panoramas=0, threshold_px=20.0, wall_segments=0,
            segments_seen=0, share_seen_under_threshold=None, share_all_unseen_or_under=None,
            median_px_seen=None,
        )  # fmt: skip


FRAME_HEADERS = {
    "X-Pixel-Metres": "Metres per pixel (the cell size, times k on downscaled maps)",
    "X-Origin": "x,y: map-frame metres of the image's lower-left corner",
}
REWARD_HEADERS = {
    **FRAME_HEADERS,
    "X-Reward-Grid": "The grid scored: angle or occupancy",
    "X-Reward-Max": "The largest reward shown (red), nats",
    "X-Reward-Candidates": "Candidate cells scored",
    "X-Panoramas": "Panoramas in the team grid",
}


_previews: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_previews_lock = threading.Lock()


def _preview_png(world) -> bytes:
    """Worlds are immutable, so a preview is kept as long as its world is: weakly, so that
    this cache never keeps a world the catalog has dropped."""
    with _previews_lock:
        png = _previews.get(world)
    if png is None:
        png = images.png_bytes(images.preview_pixels(world.solid, world.geometry))
        with _previews_lock:
            _previews[world] = png
    return png


def _png(data: bytes, geometry, extra: dict | None = None) -> Response:
    headers = {
        "X-Pixel-Metres": repr(images.pixel_metres(geometry)),
        "X-Origin": f"{geometry.origin_x_m!r},{geometry.origin_y_m!r}",
        "Cache-Control": "no-cache",
        **(extra or {}),
    }
    return Response(data, media_type="image/png", headers=headers)


@router.get(
    "/worlds/{name}/preview.png",
    response_class=Response,
    responses={
        **binary_response("image/png", "Grey PNG, row 0 on top: walls dark", FRAME_HEADERS),
        **error_responses(404, 422),
    },
)
async def world_preview(name: str, service: ServiceDep) -> Response:
    """The world's ground truth, one pixel per cell (or per k x k cells on large maps)."""
    try:
        world = await asyncio.to_thread(service.catalog.get, name)
    except WorldError as exc:
        raise HTTPException(404, str(exc)) from None
    return _png(await asyncio.to_thread(_preview_png, world), world.geometry)


def _reward_png(service, mission_id: int, grid: str) -> tuple[bytes, object, dict] | None:
    reward_map = service.reward_map(mission_id, grid)
    if reward_map is None:
        return None
    m = reward_map
    pixels = images.reward_pixels(m.states, m.geometry, m.cells, m.rewards, m.stride)
    vmax = float(m.rewards.max()) if len(m.rewards) else 0.0
    headers = {
        "X-Reward-Grid": grid,
        "X-Reward-Max": f"{vmax:.3f}",
        "X-Reward-Candidates": str(len(m.cells)),
        "X-Panoramas": str(m.panoramas),
    }
    return images.png_bytes(pixels), m.geometry, headers


@router.get(
    "/missions/{mission_id}/reward.png",
    response_class=Response,
    responses={
        **binary_response("image/png", "RGB PNG, row 0 on top: blue 0, red max", REWARD_HEADERS),
        **error_responses(404, 422),
    },
)
async def reward_png(
    mission_id: MissionId, service: ServiceDep, grid: Literal["angle", "occupancy"] = "angle"
) -> Response:
    """Heat map of the CSQMI reward over the team grid's candidate cells (blue 0, red max)."""
    result = await asyncio.to_thread(_reward_png, service, mission_id, grid)
    if result is None:
        raise HTTPException(404, f"mission {mission_id} has no map yet: no panorama is stored")
    data, geometry, headers = result
    return _png(data, geometry, headers)


@router.get(
    "/missions/{mission_id}/archive/size",
    response_model=ArchiveSize,
    responses=error_responses(404, 422),
)
async def archive_size(
    mission_id: MissionId,
    service: ServiceDep,
    include: Annotated[
        str | None,
        Query(description="Extras, as for the archive: `mcap`, `e57`, comma-separated"),
    ] = None,
) -> dict:
    """Exact once the mission is over; before, an estimate within 5 % (docs/console.md)."""
    try:
        extras = parse_include(include)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    return await asyncio.to_thread(service.archive_sizes.size, mission_id, extras)


QUALITY_HEADERS = {
    **FRAME_HEADERS,
    "X-Panoramas": "Panoramas the map holds",
    "X-Share-Under": "Share of seen known-wall segments under the threshold (empty: none seen)",
}


def _quality_png(service, mission_id: int) -> tuple[bytes, object, dict] | None:
    q = service.quality.get(mission_id)
    if q is None:
        return None
    share = q.summary["share_seen_under_threshold"]
    headers = {
        "X-Panoramas": str(q.panoramas),
        "X-Share-Under": "" if share is None else str(share),
    }
    return images.png_bytes(quality_pixels(q)), q.geometry, headers


@router.get(
    "/missions/{mission_id}/quality.png",
    response_class=Response,
    responses={
        **binary_response(
            "image/png", "RGB PNG, row 0 on top: walls red under 20 px, green over, grey unseen",
            QUALITY_HEADERS,
        ),
        **error_responses(404, 422),
    },
)  # fmt: skip
async def quality_png(mission_id: MissionId, service: ServiceDep) -> Response:
    """The live image-quality map of the known walls over the grey explored map."""
    result = await asyncio.to_thread(_quality_png, service, mission_id)
    if result is None:
        raise HTTPException(404, f"mission {mission_id} has no map yet: no panorama is stored")
    data, geometry, headers = result
    return _png(data, geometry, headers)


@router.get(
    "/missions/{mission_id}/quality",
    response_model=QualitySummary,
    responses=error_responses(404, 422),
)
async def quality_summary(mission_id: MissionId, service: ServiceDep) -> dict:
    """The live figure: the share of known wall under 20 px (and the counts behind it)."""
    q = await asyncio.to_thread(service.quality.get, mission_id)
    if q is None:
        await asyncio.to_thread(service.status, mission_id)  # 404 for an unknown mission
        return QualitySummary.empty(mission_id).model_dump()
    return q.public()
