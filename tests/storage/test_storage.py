"""Storage: the SQLite pragmas, migrations and rows on SQLite and PostgreSQL, concurrent
writers, the blob store, streamed zips, point clouds."""

from __future__ import annotations

import io
import math
import threading
import zipfile
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime

import numpy as np
import pytest
from sqlalchemy import inspect, text

from server.storage import crud
from server.storage.archive import Member, zip_stream
from server.storage.blobs import BlobStore
from server.storage.db import make_engine, migrate, session_factory
from server.storage.models import Mission, Robot
from server.storage.pointcloud import PLY_VERTEX, VoxelCloud, back_project

TABLES = {"missions", "robots", "panoramas", "decisions", "events", "uploaded_maps"}


def test_migrations_and_pragmas(tmp_path):
    url = f"sqlite:///{tmp_path / 'v.sqlite3'}"
    migrate(url)
    migrate(url)  # idempotent
    engine = make_engine(url)
    assert TABLES | {"alembic_version"} <= set(inspect(engine).get_table_names())
    with engine.connect() as c:
        assert c.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert c.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL
        assert c.execute(text("PRAGMA busy_timeout")).scalar() >= 1000
    engine.dispose()


def test_postgres_commits_are_durable(postgres):
    """PostgreSQL's own durability settings, which make_engine relies on, are on."""
    url = postgres.new_database()
    migrate(url)
    migrate(url)  # idempotent
    engine = make_engine(url)
    assert TABLES | {"alembic_version"} <= set(inspect(engine).get_table_names())
    with engine.connect() as c:
        assert c.execute(text("SHOW fsync")).scalar() == "on"
        assert c.execute(text("SHOW synchronous_commit")).scalar() == "on"
    engine.dispose()


def test_migrations_build_exactly_the_models_schema(database_url):
    """Alembic's autogenerate finds nothing to add: every model change has its migration,
    on SQLite and on PostgreSQL (where types and lengths are enforced)."""
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from server.storage.models import Base

    migrate(database_url)
    engine = make_engine(database_url)
    with engine.connect() as c:
        diffs = compare_metadata(MigrationContext.configure(c), Base.metadata)
    engine.dispose()
    assert diffs == []


def _mission(session) -> int:
    mission = Mission(name="m", world="lab", planner="angle", panorama_width=128)
    session.add(mission)
    session.commit()
    return mission.id


def test_shared_bytes_from_concurrent_writers_all_count(database_url):
    """Eight threads adding at once lose none of their bytes (one UPDATE each, not a read
    and a write that another writer can slip between)."""
    migrate(database_url)
    engine = make_engine(database_url)
    sessions = session_factory(engine)
    with sessions() as session:
        mission_id = _mission(session)
    barrier = threading.Barrier(8)

    def add(_k: int) -> None:
        barrier.wait()
        for _ in range(25):
            with sessions() as session:
                crud.add_shared_bytes(session, mission_id=mission_id, shared=3, messages=1)
                session.commit()

    with ThreadPoolExecutor(8) as pool:
        list(pool.map(add, range(8)))
    with sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        assert (mission.bytes_shared, mission.messages_shared) == (8 * 25 * 3, 8 * 25)
    engine.dispose()


def test_stored_rows_round_trip_on_both_databases(database_url):
    """Times come back as UTC instants, JSON and scan bytes unchanged, ids are 64-bit, on
    either database."""
    migrate(database_url)
    engine = make_engine(database_url)
    sessions = session_factory(engine)
    scan = np.array([[0.5, 1.0], [2.0, np.nan]], "<f4").tobytes()
    with sessions() as session:
        mission_id = _mission(session)
        robot = Robot(
            mission_id=mission_id,
            index=0,
            name="a",
            kind="sim",
            token_sha256=crud.hash_token("t"),
            start_x=1.0,
            start_y=2.0,
            x=1.0,
            y=2.0,
        )
        session.add(robot)
        session.flush()
        crud.add_panorama(session, mission_id=mission_id, robot_id=robot.id, index=0, x=1.0,
                          y=2.0, yaw=0.5, t=3.0, width=128, height=64, meta={"fov": 45.0},
                          color_sha256="a" * 64, depth_sha256="b" * 64, color_bytes=10,
                          depth_bytes=20, scan=scan, z_max_m=2.5)  # fmt: skip
        crud.add_event(session, mission_id=mission_id, kind="status", data={"reason": "x"})
        session.commit()
    with sessions() as session:
        (panorama,) = crud.list_panoramas(session, mission_id=mission_id)
        angles, ranges = crud.scan_arrays(panorama)
        assert angles.tolist() == [0.5, 1.0] and ranges[0] == 2.0 and np.isnan(ranges[1])
        assert panorama.meta == {"fov": 45.0}
        assert crud.panorama_totals(session, mission_id=mission_id) == (1, panorama.id, 30)
        assert crud.status_reasons(session) == {mission_id: "x"}
        assert crud.get_mission(session, mission_id=2**63 - 1) is None  # the API's largest id
        (event,) = crud.events_after(session, mission_id=mission_id, after_id=0)
        moment = event.created_at
        moment = moment if moment.tzinfo else moment.replace(tzinfo=UTC)
        assert abs((datetime.now(UTC) - moment).total_seconds()) < 60
    engine.dispose()


def test_blob_store_is_content_addressed(tmp_path):
    store = BlobStore(tmp_path / "blobs")
    digest = store.put(b"panorama")
    assert store.put(b"panorama") == digest and store.get(digest) == b"panorama"
    assert store.path(digest).parent.name == digest[:2]
    assert len(list((tmp_path / "blobs").rglob("*"))) == 2  # one folder, one file


def test_zip_stream_is_valid_bounded_and_checksummed():
    big = [bytes([k]) * 300_000 for k in range(20)]  # 6 MB member, produced in chunks
    members = [Member("a.json", lambda: [b"{}"]), Member("big.bin", lambda: big, False)]
    chunks = list(zip_stream(members, lambda sums: {"files": sums}))
    assert max(len(c) for c in chunks) < 2 * 1024 * 1024
    zf = zipfile.ZipFile(io.BytesIO(b"".join(chunks)))
    assert zf.testzip() is None
    assert zf.read("big.bin") == b"".join(big)
    import json

    manifest = json.loads(zf.read("manifest.json"))
    assert manifest["files"]["big.bin"]["bytes"] == 6_000_000


def test_back_projection_puts_a_cylinder_at_its_range():
    w, h, r = 64, 10, 2.0
    depth = np.full((h, w), 0.0, np.float32)
    tan_el = math.tan(math.radians(22.5)) * (1 - 2 * (np.arange(h) + 0.5) / h)
    depth[:] = (r * np.sqrt(1 + tan_el**2))[:, None]  # a vertical cylinder of radius r
    depth[0, 0] = 0  # no return: skipped
    color = np.zeros((h, w, 3), np.uint8)
    points, _colors = back_project(color, depth, 1.0, -1.0, 0.3, 45.0, 0.5)
    assert len(points) == w * h - 1
    np.testing.assert_allclose(np.hypot(points[:, 0] - 1.0, points[:, 1] + 1.0), r, rtol=1e-5)
    # The centre column faces the heading.
    centre = points[(h // 2) * w + w // 2 - 1]  # -1: pixel (0, 0) was skipped
    assert abs(math.atan2(centre[1] + 1.0, centre[0] - 1.0) - 0.3) < 2 * math.pi / w


def test_voxel_cloud_keeps_one_point_per_voxel_and_writes_ply():
    cloud = VoxelCloud(0.05)
    pts = np.array([[0.01, 0.01, 0.01], [0.02, 0.03, 0.04], [0.2, 0.0, 0.0]], np.float32)
    cloud.add(pts, np.full((3, 3), 200, np.uint8))
    cloud.add(pts + 0.001, np.zeros((3, 3), np.uint8))
    assert len(cloud) == 2
    ply = b"".join(cloud.ply_chunks(chunk=1))
    header, body = ply.split(b"end_header\n")
    assert b"element vertex 2" in header
    vertices = np.frombuffer(body, PLY_VERTEX)
    assert vertices["red"].tolist() == [200, 200]


def test_database_url_is_checked_with_a_clear_message(tmp_path):
    from pydantic import ValidationError

    from server.settings import Settings

    assert Settings(data_dir=tmp_path).database_url == f"sqlite:///{tmp_path / 'vantage.sqlite3'}"
    url = "postgresql+psycopg://u:secret@db.example:5432/v"
    assert Settings(data_dir=tmp_path, database_url=url).database_url == url
    with pytest.raises(ValidationError, match="names a mysql database; Vantage runs on sqlite"):
        Settings(database_url="mysql://u@h/v")
    with pytest.raises(ValidationError, match="is not a database URL") as bad:
        Settings(database_url="not a url :secret")
    assert "secret" not in bad.value.errors()[0]["msg"]  # what `vantage serve` prints


def test_serve_names_an_unreachable_database_in_one_line(tmp_path):
    """No traceback: one line with the URL (its password hidden) and the driver's reason."""
    import os
    import subprocess
    import sys

    from tests.api.live_server import free_port

    url = f"postgresql+psycopg://vantage:secret@127.0.0.1:{free_port()}/vantage"
    done = subprocess.run(
        [sys.executable, "-m", "server.cli", "serve", "--port", "0", "--data-dir", str(tmp_path)],
        env={**os.environ, "VANTAGE_DATABASE_URL": url},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode != 0
    assert "Traceback" not in done.stderr and "secret" not in done.stderr
    assert "cannot reach the database postgresql+psycopg://vantage:***@127.0.0.1" in done.stderr
