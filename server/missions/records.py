"""What a live mission writes: its status, robots, panoramas, decisions and events.

Each write is one transaction that also appends the operator event it causes, so the
event stream never shows what the database does not hold. Blocking: the live mission calls
these from its worker thread.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy.orm import Session, sessionmaker

from server.explore.planners import Decision, PlannerOptions
from server.missions.parameters import planner_options
from server.missions.replay import StoredPanorama, stored_panoramas
from server.missions.states import FINAL, MissionStatus, check_transition
from server.robots.protocol import PanoramaUpload
from server.storage import crud
from server.storage.blobs import BlobStore


@dataclass(frozen=True)
class StoredRobot:
    id: int
    index: int
    name: str
    kind: str
    state: str
    x: float
    y: float
    yaw: float
    travelled_m: float


@dataclass(frozen=True)
class StoredMission:
    """A mission's settings, robots and panoramas, detached from the session."""

    id: int
    status: str
    world: str
    planner: str
    seed: int
    max_panoramas: int | None
    panorama_width: int
    started_at: datetime | None
    options: PlannerOptions
    robots: tuple[StoredRobot, ...]
    panoramas: tuple[StoredPanorama, ...]


def _aware(moment: datetime | None) -> datetime | None:
    """SQLite returns naive datetimes; every stored time is UTC."""
    if moment is not None and moment.tzinfo is None:
        return moment.replace(tzinfo=UTC)
    return moment


class MissionRecords:
    """One mission's rows, read and written through crud."""

    def __init__(self, sessions: sessionmaker[Session], blobs: BlobStore, mission_id: int):
        self.sessions = sessions
        self.blobs = blobs
        self.mission_id = mission_id
        self.started_at: datetime | None = None

    def _event(self, session: Session, kind: str, data: dict):
        return crud.add_event(session, mission_id=self.mission_id, kind=kind, data=data)

    def load(self) -> StoredMission:
        with self.sessions() as session:
            m = crud.get_mission(session, mission_id=self.mission_id)
            if m is None:
                raise LookupError(f"no mission {self.mission_id}")
            robots = tuple(
                StoredRobot(r.id, r.index, r.name, r.kind, r.state, r.x, r.y, r.yaw, r.travelled_m)
                for r in m.robots
            )
            panoramas = tuple(stored_panoramas(session, self.mission_id))
            self.started_at = _aware(m.started_at)
            return StoredMission(
                m.id,
                m.status,
                m.world,
                m.planner,
                m.seed,
                m.max_panoramas,
                m.panorama_width,
                self.started_at,
                planner_options(m.parameters, m.planner),
                robots,
                panoramas,
            )

    def write_status(self, target: MissionStatus, termination: str | None) -> dict:
        """Move the mission to `target` (IllegalTransitionError if it may not); the event."""
        with self.sessions() as session:
            mission = crud.get_mission(session, mission_id=self.mission_id)
            check_transition(mission.status, target)
            mission.status = target.value
            now = datetime.now(UTC)
            if target is MissionStatus.RUNNING and mission.started_at is None:
                mission.started_at = now
            if target in FINAL:
                mission.finished_at = now
                mission.termination = termination
                for robot in mission.robots:
                    robot.state = "stopped"
            event = self._event(session, "status", {"status": target.value, "reason": termination})
            session.commit()
            self.started_at = _aware(mission.started_at)
            return crud.event_dict(event)

    def write_robot(
        self, robot_id: int, state: str, pose, kind: str, data: dict, token_sha256=None
    ) -> dict:
        """A robot's state and pose (and a new token's hash); the `kind` event."""
        with self.sessions() as session:
            row = crud.get_robot(session, robot_id=robot_id)
            row.state = state
            row.x, row.y, row.yaw = pose
            if token_sha256:
                row.token_sha256 = token_sha256
            event = self._event(session, kind, {"robot": row.name, **data})
            session.commit()
            return crud.event_dict(event)

    def store_panorama(
        self, robot_id: int, header: PanoramaUpload, payloads: dict, travelled_m: float
    ) -> tuple[int, dict]:
        """Blobs first, then the row and its event in one commit: (panorama id, event)."""
        color_sha, depth_sha = self.blobs.put(payloads["color"]), self.blobs.put(payloads["depth"])
        now = datetime.now(UTC)
        t = (now - (self.started_at or now)).total_seconds()
        meta = {
            "vertical_fov_deg": header.vertical_fov_deg,
            "camera_height_m": header.camera_height_m,
            "depth_scale": 1000,
            "depth_kind": "range",
        }
        with self.sessions() as session:
            row = crud.add_panorama(
                session,
                mission_id=self.mission_id,
                robot_id=robot_id,
                index=header.index,
                x=header.x,
                y=header.y,
                yaw=header.yaw,
                t=t,
                width=header.width,
                height=header.height,
                meta=meta,
                color_sha256=color_sha,
                depth_sha256=depth_sha,
                color_bytes=len(payloads["color"]),
                depth_bytes=len(payloads["depth"]),
                scan=payloads["scan"],
                z_max_m=header.z_max_m,
            )
            robot = crud.get_robot(session, robot_id=robot_id)
            robot.x, robot.y, robot.yaw, robot.state = header.x, header.y, header.yaw, "idle"
            robot.travelled_m = travelled_m
            session.flush()
            data = {
                "id": row.id,
                "robot": robot.name,
                "index": header.index,
                "x": header.x,
                "y": header.y,
                "yaw": header.yaw,
                "t": round(t, 3),
                "width": header.width,
                "height": header.height,
            }
            event = self._event(session, "panorama", data)
            session.commit()
            return row.id, crud.event_dict(event)

    def set_area(self, area_m2: float) -> None:
        with self.sessions() as session:
            crud.get_mission(session, mission_id=self.mission_id).area_covered_m2 = area_m2
            session.commit()

    def store_decision(self, robot_id: int, robot_name: str, decision: Decision) -> dict:
        """The decision record and its summary event."""
        record = decision.to_dict()
        with self.sessions() as session:
            crud.add_decision(
                session,
                mission_id=self.mission_id,
                robot_id=robot_id,
                record=record,
                goal=decision.goal_xy,
                termination=decision.termination,
            )
            summary = {
                "robot": robot_name,
                "goal": record["goal"],
                "reward": record["reward"],
                "cost": record["cost"],
                "termination": decision.termination,
                "candidates": record["candidates"][:3],
            }
            event = self._event(session, "decision", summary)
            session.commit()
            return crud.event_dict(event)

    def add_shared_bytes(self, shared: int, messages: int) -> None:
        with self.sessions() as session:
            crud.add_shared_bytes(
                session, mission_id=self.mission_id, shared=shared, messages=messages
            )
            session.commit()

    def panorama_id(self, robot_id: int, index: int) -> int | None:
        with self.sessions() as session:
            return crud.panorama_id(session, robot_id=robot_id, index=index)
