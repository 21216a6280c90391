"""Whether the server is up, and what it speaks (the one route without the API key)."""

from __future__ import annotations

from fastapi import APIRouter

from server import __version__
from server.api.deps import ServiceDep
from server.api.schemas import Health
from server.robots.protocol import PROTOCOL_VERSION

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", response_model=Health)
async def health(service: ServiceDep) -> Health:
    """Memory only, so on the event loop: no worker thread to wait for."""
    return Health(
        status="ok",
        version=__version__,
        protocol=PROTOCOL_VERSION,
        live_missions=service.live_count(),
    )
