"""The planners a mission can name (the registry, server/explore/registry.py)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.schemas import PlannerPublic
from server.explore.registry import PLANNERS

router = APIRouter(prefix="/api", tags=["planners"])


@router.get("/planners", response_model=list[PlannerPublic])
def list_planners() -> list[PlannerPublic]:
    """Every planner, in the registry's order; only `live` ones can run a mission."""
    return [PlannerPublic.from_spec(spec) for spec in PLANNERS.values()]
