"""Where the console finds the viser view."""

from __future__ import annotations

from fastapi import APIRouter, Request

router = APIRouter(prefix="/api", tags=["viewer"])


@router.get("/viewer")
def viewer_info(request: Request) -> dict:
    """{"enabled": bool, "port": int | None}: the console embeds http://<page host>:<port>/."""
    viewer = getattr(request.app.state, "viewer", None)
    return {"enabled": viewer is not None, "port": getattr(viewer, "port", None)}
