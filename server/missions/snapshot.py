"""One mission as the scene draws it, read from the database (and live poses when running)."""

from __future__ import annotations

from dataclasses import dataclass

from server.explore.grid import AngleGrid
from server.missions.parameters import planner_options
from server.missions.replay import StoredPanorama
from server.storage import crud


@dataclass(frozen=True)
class RobotView:
    id: int
    """The robot's row id (panoramas name their robot by it)."""
    index: int
    name: str
    state: str
    x: float
    y: float
    yaw: float
    goal: tuple[float, float] | None = None


@dataclass(frozen=True)
class MissionSnapshot:
    """What the scene shows of a mission at one moment."""

    id: int
    name: str
    status: str
    world: str
    robots: tuple[RobotView, ...]
    panoramas: tuple[StoredPanorama, ...]
    decisions: tuple[dict, ...]
    """Records with "id" and "robot" (its name), oldest first."""
    grid: AngleGrid
    """The team grid with 4 angle layers, whatever grid the planner used."""
    exclusion_radius_m: float

    @property
    def robot_names(self) -> dict[int, str]:
        """robot index -> name."""
        return {r.index: r.name for r in self.robots}

    @property
    def robot_index(self) -> dict[int, int]:
        """robot row id -> robot index."""
        return {r.id: r.index for r in self.robots}


def list_missions(service) -> list[tuple[int, str, str]]:
    """(id, name, status) of every mission, newest first."""
    with service.sessions() as session:
        rows = [(m.id, m.name, m.status) for m in crud.list_missions(session)]
    return rows[::-1]


def mission_version(service, mission_id: int) -> tuple | None:
    """Changes whenever the snapshot would, poses aside; None for an unknown mission."""
    with service.sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        if mission is None:
            return None
        last_decision = crud.last_decision_id(session, mission_id=mission_id)
        counts = crud.panorama_counts(session, mission_id=mission_id)
        return (mission.status, sum(counts.values()), last_decision)


def live_poses(service, mission_id: int) -> dict[str, RobotView] | None:
    """Poses of a live mission's robots, from memory; None when it is not live."""
    live = service.live_robots(mission_id)
    if live is None:
        return None
    views = {}
    for name, r in live.items():
        pose, goal = r["pose"], r["goal"]
        views[name] = RobotView(
            r["id"],
            r["index"],
            name,
            r["state"],
            pose["x"],
            pose["y"],
            pose["yaw"],
            None if goal is None else tuple(goal),
        )
    return views


def load_snapshot(service, mission_id: int) -> MissionSnapshot:
    """The mission as stored, with live poses over the stored ones. LookupError if missing."""
    grid, panoramas = service.mission_grid(mission_id, 4)
    with service.sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        if mission is None:
            raise LookupError(f"no mission {mission_id}")
        names = {r.id: r.name for r in mission.robots}
        robots = [
            RobotView(r.id, r.index, r.name, r.state, r.x, r.y, r.yaw) for r in mission.robots
        ]
        decisions = tuple(
            {**d.record, "id": d.id, "robot": names[d.robot_id]}
            for d in crud.list_decisions(session, mission_id=mission_id)
        )
        head = (mission.id, mission.name, mission.status, mission.world)
        options = planner_options(mission.parameters, mission.planner)
    live = live_poses(service, mission_id) or {}
    robots = tuple(live.get(r.name, r) for r in robots)
    return MissionSnapshot(
        *head, robots, tuple(panoramas), decisions, grid, options.exclusion_radius_m
    )
