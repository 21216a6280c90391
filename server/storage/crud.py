"""Database operations the routes and the mission runner share (keyword-only, one session)."""

from __future__ import annotations

import hashlib
import secrets

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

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


def list_missions(session: Session) -> list[Mission]:
    return list(session.scalars(select(Mission).order_by(Mission.id)))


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


def list_panoramas(session: Session, *, mission_id: int) -> list[Panorama]:
    return list(
        session.scalars(
            select(Panorama).where(Panorama.mission_id == mission_id).order_by(Panorama.id)
        )
    )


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


def get_uploaded_map(session: Session, *, name: str) -> UploadedMap | None:
    return session.scalar(select(UploadedMap).where(UploadedMap.name == name))


def list_uploaded_maps(session: Session) -> list[UploadedMap]:
    return list(session.scalars(select(UploadedMap).order_by(UploadedMap.id)))


def scan_arrays(panorama: Panorama) -> tuple[np.ndarray, np.ndarray]:
    scan = np.frombuffer(panorama.scan, dtype="<f4").reshape(2, -1).astype(np.float64)
    return scan[0], scan[1]
