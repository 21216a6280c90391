"""The reads the operator polls, on SQLite and PostgreSQL: the mission list costs the same
number of statements for one mission as for many, its batched panorama counts equal the
per-mission ones, and the panorama listing leaves the scans unread."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import event
from sqlalchemy.exc import InvalidRequestError

from server.storage import crud
from server.storage.db import make_engine, migrate, session_factory
from server.storage.models import Mission, Robot

SCAN = np.array([[0.0, 1.0], [2.0, 3.0]], "<f4").tobytes()


def _add_mission(session, panoramas_per_robot: tuple[int, ...], reason: str | None) -> int:
    mission = Mission(name="m", world="lab", planner="angle", panorama_width=128)
    robots = []
    for i in reversed(range(len(panoramas_per_robot))):  # ids in the opposite order of index
        robot = Robot(index=i, name=f"r{i}", kind="sim", token_sha256=crud.hash_token(f"t{i}"),
                      start_x=0.0, start_y=0.0, x=0.0, y=0.0)  # fmt: skip
        session.add(robot)
        robots.insert(0, robot)
        mission.robots.append(robot)
    session.add(mission)
    session.flush()
    for robot, n in zip(robots, panoramas_per_robot, strict=True):
        for k in range(n):
            crud.add_panorama(session, mission_id=mission.id, robot_id=robot.id, index=k,
                              x=1.0, y=2.0, yaw=0.0, t=k, width=128, height=64, meta={},
                              color_sha256="a" * 64, depth_sha256="b" * 64, color_bytes=1,
                              depth_bytes=1, scan=SCAN, z_max_m=2.5)  # fmt: skip
    crud.add_event(session, mission_id=mission.id, kind="status", data={"reason": "old"})
    crud.add_event(session, mission_id=mission.id, kind="status", data={"reason": reason})
    session.commit()
    return mission.id


def _list_statements(engine, sessions) -> tuple[int, dict]:
    """(statements executed, mission id -> (robot names, counts, reason)) for what the
    mission list reads."""
    statements = []

    def count(*_args) -> None:
        statements.append(1)

    event.listen(engine, "before_cursor_execute", count)
    try:
        with sessions() as session:
            missions = crud.list_missions(session)
            counts = crud.panorama_counts_by_mission(session)
            reasons = crud.status_reasons(session)
            seen = {
                m.id: ([r.name for r in m.robots], counts.get(m.id, {}), reasons.get(m.id))
                for m in missions
            }
    finally:
        event.remove(engine, "before_cursor_execute", count)
    return len(statements), seen


@pytest.fixture
def stores(database_url):
    migrate(database_url)
    engine = make_engine(database_url)
    yield engine, session_factory(engine)
    engine.dispose()


def test_the_mission_list_reads_in_as_many_statements_for_many_missions(stores):
    engine, sessions = stores
    with sessions() as session:
        _add_mission(session, (2, 1), "server restarted")
    one, _ = _list_statements(engine, sessions)
    with sessions() as session:
        for k in range(5):
            _add_mission(session, (k, 0, 3), None if k % 2 else "goal reached")
    many, seen = _list_statements(engine, sessions)
    assert many == one
    assert len(seen) == 6
    with sessions() as session:  # the per-mission reads are the oracle
        for mission_id, (names, counts, reason) in seen.items():
            mission = crud.get_mission(session, mission_id=mission_id)
            assert names == [r.name for r in mission.robots]  # lazily loaded, by index
            assert names == sorted(names)
            session.expunge_all()
            joined = crud.mission_with_robots(session, mission_id=mission_id)
            assert [r.name for r in joined.robots] == names
            assert counts == crud.panorama_counts(session, mission_id=mission_id)
            by_one = crud.status_reasons(session, mission_ids=[mission_id])
            assert reason == by_one.get(mission_id)
    assert [seen[m][2] for m in sorted(seen)] == ["server restarted", "goal reached", None,
                                                  "goal reached", None, "goal reached"]  # fmt: skip


def test_the_panorama_listing_leaves_scans_unread(stores):
    _engine, sessions = stores
    with sessions() as session:
        mission_id = _add_mission(session, (3, 2), None)
    with sessions() as session:
        full = crud.list_panoramas(session, mission_id=mission_id)
        assert [p.scan for p in full] == [SCAN] * 5
    with sessions() as session:
        listed = crud.list_panoramas(session, mission_id=mission_id, scans=False)
        assert [(p.id, p.robot_id, p.index) for p in listed] == [
            (p.id, p.robot_id, p.index) for p in full
        ]
        with pytest.raises(InvalidRequestError):
            listed[0].scan  # noqa: B018 - the read that must not happen
