"""Storage: the SQLite pragmas and migrations, the blob store, streamed zips, point clouds."""

from __future__ import annotations

import io
import math
import zipfile

import numpy as np
from sqlalchemy import inspect, text

from server.storage.archive import Member, zip_stream
from server.storage.blobs import BlobStore
from server.storage.db import make_engine, migrate
from server.storage.pointcloud import PLY_VERTEX, VoxelCloud, back_project


def test_migrations_and_pragmas(tmp_path):
    url = f"sqlite:///{tmp_path / 'v.sqlite3'}"
    migrate(url)
    migrate(url)  # idempotent
    engine = make_engine(url)
    tables = set(inspect(engine).get_table_names())
    assert {
        "missions",
        "robots",
        "panoramas",
        "decisions",
        "events",
        "uploaded_maps",
        "alembic_version",
    } <= tables
    with engine.connect() as c:
        assert c.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert c.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL
        assert c.execute(text("PRAGMA busy_timeout")).scalar() >= 1000
    engine.dispose()


def test_migrations_build_exactly_the_models_schema(tmp_path):
    """Alembic's autogenerate finds nothing to add: every model change has its migration."""
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from server.storage.models import Base

    url = f"sqlite:///{tmp_path / 'v.sqlite3'}"
    migrate(url)
    engine = make_engine(url)
    with engine.connect() as c:
        diffs = compare_metadata(MigrationContext.configure(c), Base.metadata)
    engine.dispose()
    assert diffs == []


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
