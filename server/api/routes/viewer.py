"""Whether the 3D view runs. The console embeds it at /viewer/missions/<id>/ (the API's own
origin and key, server/api/routes/viewer_proxy.py); `port` is viser's own, on the loopback
only, an internal detail that browsers do not use."""

from __future__ import annotations

from fastapi import APIRouter, Request

from server.api.schemas import ViewerInfo

router = APIRouter(prefix="/api", tags=["viewer"])


@router.get("/viewer", response_model=ViewerInfo)
def viewer_info(request: Request) -> ViewerInfo:
    viewer = getattr(request.app.state, "viewer", None)
    return ViewerInfo(enabled=viewer is not None, port=getattr(viewer, "port", None))
