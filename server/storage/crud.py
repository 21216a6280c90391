"""Database operations the routes and the mission runner share (keyword-only, one session)."""

from __future__ import annotations

import hashlib
import secrets

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, defer, joinedload

from server.storage.models import Decision, Event, Mission, Panorama, Robot, UploadedMap


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    return secrets.token_urlsafe(24)


def add_event(session: Session, *, mission_id: int, kind: str, data: dict) -> Event:
    event = Event(mission_id=mission_id, kind=kind, data=data)
    session.add(event)
    return event


def event_dict(event: Event) -> dict:
    return {
        "id": event.id,
        "mission": event.mission_id,
        "type": event.kind,
        "data": event.data,
        "time": event.created_at.isoformat(),
    }


def get_mission(session: Session, *, mission_id: int) -> Mission | None:
    return session.get(Mission, mission_id)


def mission_with_robots(session: Session, *, mission_id: int) -> Mission | None:
    """A mission and its robots in one query."""
    query = select(Mission).options(joinedload(Mission.robots)).where(Mission.id == mission_id)
    return session.scalars(query).unique().one_or_none()


def list_missions(session: Session) -> list[Mission]:
    """Every mission with its robots, in one query (not one more per mission)."""
    query = select(Mission).options(joinedload(Mission.robots)).order_by(Mission.id)
    return list(session.scalars(query).unique())


def robot_by_token(session: Session, *, token: str) -> Robot | None:
    return session.scalar(select(Robot).where(Robot.token_sha256 == hash_token(token)))


def panorama_counts(session: Session, *, mission_id: int) -> dict[int, int]:
    """robot id -> number of stored panoramas."""
    rows = session.execute(
        select(Panorama.robot_id, func.count())
        .where(Panorama.mission_id == mission_id)
        .group_by(Panorama.robot_id)
    )
    return {robot_id: n for robot_id, n in rows}


def panorama_counts_by_mission(session: Session) -> dict[int, dict[int, int]]:
    """mission id -> robot id -> number of stored panoramas, for every mission at once."""
    rows = session.execute(
        select(Panorama.mission_id, Panorama.robot_id, func.count()).group_by(
            Panorama.mission_id, Panorama.robot_id
        )
    )
    counts: dict[int, dict[int, int]] = {}
    for mission_id, robot_id, n in rows:
        counts.setdefault(mission_id, {})[robot_id] = n
    return counts


def list_panoramas(session: Session, *, mission_id: int, scans: bool = True) -> list[Panorama]:
    """A mission's panoramas in id order; without `scans`, their planning scans are not read
    (a listing needs only poses and sizes)."""
    query = select(Panorama).where(Panorama.mission_id == mission_id).order_by(Panorama.id)
    if not scans:
        query = query.options(defer(Panorama.scan, raiseload=True))
    return list(session.scalars(query))


def list_decisions(session: Session, *, mission_id: int) -> list[Decision]:
    return list(
        session.scalars(
            select(Decision).where(Decision.mission_id == mission_id).order_by(Decision.id)
        )
    )


def events_after(session: Session, *, mission_id: int, after_id: int, limit: int = 1000):
    return list(
        session.scalars(
            select(Event)
            .where(Event.mission_id == mission_id, Event.id > after_id)
            .order_by(Event.id)
            .limit(limit)
        )
    )


def status_reasons(session: Session, *, mission_ids: list[int] | None = None) -> dict[int, str]:
    """mission id -> the reason of its latest status event (e.g. "server restarted"), for
    the missions whose latest status change gave one (all missions when ids are None)."""
    latest = select(func.max(Event.id)).where(Event.kind == "status")
    if mission_ids is not None:
        latest = latest.where(Event.mission_id.in_(mission_ids))
    rows = session.execute(
        select(Event.mission_id, Event.data).where(Event.id.in_(latest.group_by(Event.mission_id)))
    )
    return {mission_id: data["reason"] for mission_id, data in rows if data.get("reason")}


def get_robot(session: Session, *, robot_id: int) -> Robot | None:
    return session.get(Robot, robot_id)


def panorama_id(session: Session, *, robot_id: int, index: int) -> int | None:
    """The id of a robot's panorama `index`, if it is stored."""
    return session.scalar(
        select(Panorama.id).where(Panorama.robot_id == robot_id, Panorama.index == index)
    )


def panorama_totals(session: Session, *, mission_id: int) -> tuple[int, int, int]:
    """(count, last id or 0, colour + depth bytes) of a mission's panoramas."""
    n, last, png_bytes = session.execute(
        select(
            func.count(Panorama.id),
            func.max(Panorama.id),
            func.coalesce(func.sum(Panorama.color_bytes + Panorama.depth_bytes), 0),
        ).where(Panorama.mission_id == mission_id)
    ).one()
    return int(n), int(last or 0), int(png_bytes)


def last_decision_id(session: Session, *, mission_id: int) -> int:
    """The newest decision's id, 0 when there is none."""
    last = session.scalar(select(func.max(Decision.id)).where(Decision.mission_id == mission_id))
    return int(last or 0)


def add_panorama(session: Session, **fields) -> Panorama:
    """A new panorama row from its column values (see models.Panorama)."""
    row = Panorama(**fields)
    session.add(row)
    return row


def add_decision(
    session: Session,
    *,
    mission_id: int,
    robot_id: int,
    record: dict,
    goal: tuple[float, float] | None,
    termination: str | None,
) -> Decision:
    row = Decision(
        mission_id=mission_id,
        robot_id=robot_id,
        record=record,
        goal_x=None if goal is None else goal[0],
        goal_y=None if goal is None else goal[1],
        termination=termination,
    )
    session.add(row)
    return row


def add_shared_bytes(session: Session, *, mission_id: int, shared: int, messages: int) -> None:
    # One UPDATE, not read-then-write: two writers at once (PostgreSQL's READ COMMITTED lets
    # them interleave) must not lose either's bytes.
    session.execute(
        update(Mission)
        .where(Mission.id == mission_id)
        .values(
            bytes_shared=Mission.bytes_shared + shared,
            messages_shared=Mission.messages_shared + messages,
        )
        .execution_options(synchronize_session=False)
    )


def get_uploaded_map(session: Session, *, name: str) -> UploadedMap | None:
    return session.scalar(select(UploadedMap).where(UploadedMap.name == name))


def list_uploaded_maps(session: Session) -> list[UploadedMap]:
    return list(session.scalars(select(UploadedMap).order_by(UploadedMap.id)))


def scan_arrays(panorama: Panorama) -> tuple[np.ndarray, np.ndarray]:
    scan = np.frombuffer(panorama.scan, dtype="<f4").reshape(2, -1).astype(np.float64)
    return scan[0], scan[1]
