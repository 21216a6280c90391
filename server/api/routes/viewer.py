"""Where the console finds the viser view."""

from __future__ import annotations

from fastapi import APIRouter, Request

from server.api.schemas import ViewerInfo

router = APIRouter(prefix="/api", tags=["viewer"])


@router.get("/viewer", response_model=ViewerInfo)
def viewer_info(request: Request) -> ViewerInfo:
    """The console embeds http://<page host>:<port>/ when the view is enabled."""
    viewer = getattr(request.app.state, "viewer", None)
    return ViewerInfo(enabled=viewer is not None, port=getattr(viewer, "port", None))
