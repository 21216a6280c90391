"""A stored image that cannot be decoded, or is gone, never makes a mission's archive fail: the
archive still streams (200, a valid zip), the point cloud leaves that panorama out and
manifest.json lists each problem file with its reason.

The missions are written straight into a running server's database and blob store, as a
broken robot's panoramas would have been stored.
"""

from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np
import pytest
from PIL import Image

from server.storage.blobs import BlobStore
from server.storage.db import make_engine, session_factory
from server.storage.models import Mission, Panorama, Robot

W, H = 64, 12
CORRUPT_PNG = b"\x89PNG\r\n\x1a\n" + np.random.default_rng(7).bytes(3000)
"""A PNG signature and random bytes: what a broken robot once sent."""


def png(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()


def scan() -> bytes:
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    return np.stack([angles, np.full(360, 1.5)]).astype("<f4").tobytes()


@pytest.fixture(scope="module")
def store(server):
    """(sessions, blobs) of the module's server: its database and blob folder."""
    engine = make_engine(server.database_url)
    yield session_factory(engine), BlobStore(server.data_dir / "blobs")
    engine.dispose()


def stored_mission(store, colors: list[bytes]) -> tuple[int, list[dict]]:
    """A completed lab mission with one robot and a panorama per colour PNG, written
    straight into the server's database and blob store (the depth images are good)."""
    sessions, blobs = store
    depth = png(np.full((H, W), 1500, np.uint16))  # 1.5 m everywhere
    with sessions() as session:
        mission = Mission(
            name="broken",
            world="lab",
            planner="angle",
            status="completed",
            termination="panorama budget reached",
            panorama_width=W,
            parameters={},
        )
        robot = Robot(
            index=0,
            name="a",
            kind="sim",
            token_sha256="0" * 64,
            start_x=0.0,
            start_y=0.0,
            x=0.0,
            y=0.0,
        )
        mission.robots.append(robot)
        session.add(mission)
        session.flush()
        for index, color in enumerate(colors):
            session.add(
                Panorama(
                    mission_id=mission.id,
                    robot_id=robot.id,
                    index=index,
                    x=0.0,
                    y=0.0,
                    yaw=0.0,
                    t=float(index),
                    width=W,
                    height=H,
                    meta={},
                    color_sha256=blobs.put(color),
                    depth_sha256=blobs.put(depth),
                    color_bytes=len(color),
                    depth_bytes=len(depth),
                    scan=scan(),
                    z_max_m=4.5,
                )
            )
        session.commit()
        rows = [
            {"color": p.color_sha256, "depth": p.depth_sha256}
            for p in session.query(Panorama).filter_by(mission_id=mission.id).order_by("id")
        ]
        return mission.id, rows


def archive(client, mission_id: int) -> zipfile.ZipFile:
    response = client.get(f"/api/missions/{mission_id}/archive")
    assert response.status_code == 200, response.text
    zf = zipfile.ZipFile(io.BytesIO(response.content))
    assert zf.testzip() is None
    return zf


def ply_vertices(zf: zipfile.ZipFile) -> int:
    header = zf.read("pointcloud.ply").split(b"end_header\n")[0].decode()
    return int(header.split("element vertex ")[1].split()[0])


def test_undecodable_colour_png_is_listed_and_left_out_of_the_cloud(client, store):
    good = png(np.full((H, W, 3), 120, np.uint8))
    mission_id, _ = stored_mission(store, [good, CORRUPT_PNG])
    zf = archive(client, mission_id)
    manifest = json.loads(zf.read("manifest.json"))
    [problem] = manifest["problems"]
    assert problem["file"] == "panoramas/a/1_color.png"
    assert "cannot decode" in problem["reason"] and "pointcloud.ply" in problem["reason"]
    # Stored as received, so the archive stays a faithful copy; its checksum is listed.
    assert zf.read("panoramas/a/1_color.png") == CORRUPT_PNG
    assert "panoramas/a/1_color.png" in manifest["files"]
    assert ply_vertices(zf) > 0  # the good panorama is in the cloud
    size = client.get(f"/api/missions/{mission_id}/archive/size").json()
    assert size == {"bytes": size["bytes"], "exact": True} and size["bytes"] > 0


def test_every_panorama_bad_still_gives_an_archive(client, store):
    mission_id, _ = stored_mission(store, [CORRUPT_PNG, b"not a png at all"])
    zf = archive(client, mission_id)
    files = [p["file"] for p in json.loads(zf.read("manifest.json"))["problems"]]
    assert files == ["panoramas/a/0_color.png", "panoramas/a/1_color.png"]
    assert ply_vertices(zf) == 0


def test_missing_blob_is_left_out_and_listed(client, store):
    good = png(np.full((H, W, 3), 90, np.uint8))
    mission_id, rows = stored_mission(store, [good, png(np.full((H, W, 3), 30, np.uint8))])
    assert archive(client, mission_id)  # builds the cloud while every file is there
    store[1].path(rows[0]["color"]).unlink()
    zf = archive(client, mission_id)
    assert "panoramas/a/0_color.png" not in zf.namelist()
    assert "panoramas/a/1_color.png" in zf.namelist()
    [problem] = json.loads(zf.read("manifest.json"))["problems"]
    assert problem["file"] == "panoramas/a/0_color.png" and "missing" in problem["reason"]
