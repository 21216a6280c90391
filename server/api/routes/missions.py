"""Missions: create, list, read, and the operator's start / pause / resume / stop."""

from __future__ import annotations

import math

from fastapi import APIRouter

from server.api.deps import (
    MissionId,
    ReadSessionDep,
    ServiceDep,
    SessionDep,
    SettingsDep,
    mission_or_404,
)
from server.api.errors import error_responses
from server.api.schemas import ActionResult, MissionCreate, MissionCreated, MissionPublic
from server.explore.registry import planner_spec
from server.missions.parameters import options_document
from server.missions.states import ACTIONS
from server.storage import crud
from server.storage.models import Mission, Robot
from server.worlds.starts import check_starts, team_starts

router = APIRouter(prefix="/api/missions", tags=["missions"])


def _starts(body: MissionCreate, world, radius_m: float) -> list[tuple[float, float]]:
    given = [r.start for r in body.robots if r.start is not None]
    defaults = iter(
        s
        for s in world.starts
        if all(math.hypot(s[0] - g[0], s[1] - g[1]) >= 2 * radius_m for g in given)
    )
    starts = []
    for robot in body.robots:
        start = robot.start if robot.start is not None else next(defaults, None)
        starts.append(None if start is None else (float(start[0]), float(start[1])))
    if None in starts:
        # Robots beyond the world's defaults are placed beside the first start.
        placed = iter(
            team_starts(
                world, [s for s in starts if s is not None], len(starts), robot_radius_m=radius_m
            )[len(starts) - starts.count(None) :]
        )
        starts = [s if s is not None else next(placed) for s in starts]
    check_starts(world, starts, radius_m)
    return starts


def mission_public(
    mission: Mission, counts: dict[int, int], live: dict | None, reason: str | None = None
) -> dict:
    """A MissionPublic body: the stored mission, its robots updated from the live runner;
    `reason` is its latest status change's (crud.status_reasons)."""
    robots = []
    for r in mission.robots:
        stored = {
            "id": r.id,
            "name": r.name,
            "index": r.index,
            "kind": r.kind,
            "state": r.state,
            "pose": {"x": r.x, "y": r.y, "yaw": r.yaw},
            "goal": None,
            "panoramas": counts.get(r.id, 0),
            "travelled_m": round(r.travelled_m, 3),
            "start": [r.start_x, r.start_y],
        }
        if live and r.name in live:
            stored.update(live[r.name])
        robots.append(stored)
    return {
        "id": mission.id,
        "name": mission.name,
        "world": mission.world,
        "planner": mission.planner,
        "status": mission.status,
        "termination": mission.termination,
        "status_reason": reason,
        "panorama_width": mission.panorama_width,
        "max_panoramas": mission.max_panoramas,
        "seed": mission.seed,
        "panorama_count": sum(counts.values()),
        "bytes_shared": mission.bytes_shared,
        "area_covered_m2": mission.area_covered_m2,
        "robots": robots,
        "created_at": mission.created_at.isoformat(),
        "started_at": mission.started_at.isoformat() if mission.started_at else None,
        "finished_at": mission.finished_at.isoformat() if mission.finished_at else None,
    }


@router.post("", status_code=201, response_model=MissionCreated, responses=error_responses(422))
def create_mission(
    body: MissionCreate, session: SessionDep, service: ServiceDep, settings: SettingsDep
) -> dict:
    """A mission in state `created`, its robots at their starts (checked against the world)."""
    world = service.catalog.get(body.world)
    options = planner_spec(body.planner).options(speed_mps=settings.sim_speed_mps)
    starts = _starts(body, world, options.robot_radius_m)
    mission = Mission(
        name=body.name,
        world=body.world,
        planner=body.planner,
        status="created",
        panorama_width=body.panorama_width or settings.default_panorama_width,
        max_panoramas=body.max_panoramas,
        seed=body.seed,
        parameters={
            "planner_options": options_document(options),
            "sim_speed_mps": settings.sim_speed_mps,
        },
    )
    tokens = {}
    for i, (spec, (x, y)) in enumerate(zip(body.robots, starts, strict=True)):
        token = crud.new_token()
        tokens[spec.name] = token
        mission.robots.append(
            Robot(
                index=i,
                name=spec.name,
                kind=spec.kind,
                token_sha256=crud.hash_token(token),
                start_x=x,
                start_y=y,
                x=x,
                y=y,
                yaw=0.0,
                state="offline",
            )
        )
    session.add(mission)
    session.flush()
    crud.add_event(
        session, mission_id=mission.id, kind="status", data={"status": "created", "reason": None}
    )
    session.commit()
    out = mission_public(mission, {}, None)
    for robot in out["robots"]:
        # Shown once: the database keeps only the hash. Sim robots get fresh tokens at start.
        robot["token"] = tokens[robot["name"]]
    return out


@router.get("", response_model=list[MissionPublic])
def list_missions(session: ReadSessionDep, service: ServiceDep) -> list[dict]:
    """Every mission, oldest first: four queries however many missions there are."""
    missions = crud.list_missions(session)
    counts = crud.panorama_counts_by_mission(session)
    reasons = crud.status_reasons(session)
    return [
        mission_public(m, counts.get(m.id, {}), service.live_robots(m.id), reasons.get(m.id))
        for m in missions
    ]


@router.get("/{mission_id}", response_model=MissionPublic, responses=error_responses(404, 422))
def get_mission(mission_id: MissionId, session: ReadSessionDep, service: ServiceDep) -> dict:
    mission = mission_or_404(session, mission_id)
    counts = crud.panorama_counts(session, mission_id=mission_id)
    reason = crud.status_reasons(session, mission_ids=[mission_id]).get(mission_id)
    return mission_public(mission, counts, service.live_robots(mission_id), reason)


def _action_route(action: str):
    """POST /{mission_id}/<action>: the operator's verb; 409 if the state does not allow it."""

    async def act(mission_id: MissionId, service: ServiceDep) -> ActionResult:
        return ActionResult(id=mission_id, status=await service.act(mission_id, action))

    act.__doc__ = f"{action.capitalize()} the mission; its status after it."
    return act


for _action in ACTIONS:
    router.add_api_route(
        f"/{{mission_id}}/{_action}",
        _action_route(_action),
        methods=["POST"],
        name=f"{_action}_mission",
        response_model=ActionResult,
        responses=error_responses(404, 409, 422),
    )
