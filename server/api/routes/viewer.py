"""Where the console finds the 3D view: under the API's own origin, /viewer/missions/<id>/."""

from __future__ import annotations

from fastapi import APIRouter, Request

from server.api.schemas import ViewerInfo

router = APIRouter(prefix="/api", tags=["viewer"])


class ViewerLink(ViewerInfo):
    path: str | None
    """The frame's path for a mission, `{id}` to fill in (the key or the console's cookie
    opens it); none when the view is off."""


@router.get("/viewer", response_model=ViewerLink)
def viewer_info(request: Request) -> ViewerLink:
    """The console embeds <path> with the mission's id. `port` is viser's own, on the
    loopback only: an internal detail, not for browsers."""
    viewer = getattr(request.app.state, "viewer", None)
    return ViewerLink(
        enabled=viewer is not None,
        port=getattr(viewer, "port", None),
        path="/viewer/missions/{id}/" if viewer is not None else None,
    )
