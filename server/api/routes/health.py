from __future__ import annotations

from fastapi import APIRouter

from server import __version__
from server.api.deps import ServiceDep
from server.robots.protocol import PROTOCOL_VERSION

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health")
def health(service: ServiceDep) -> dict:
    return {
        "status": "ok",
        "version": __version__,
        "protocol": PROTOCOL_VERSION,
        "live_missions": service.live_count(),
    }
