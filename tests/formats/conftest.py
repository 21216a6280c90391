"""Fixtures: one real `vantage serve` with a finished two-robot lab mission, its archive with
both extras, and its MCAP and E57 downloads, shared by the module's tests."""

from __future__ import annotations

import io
import sys
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "api"))
from live_server import ServerProcess, lab_mission, wait_status

PLY_VERTEX = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
)


def read_ply(data: bytes) -> np.ndarray:
    header, body = data.split(b"end_header\n", 1)
    n = int(header.decode().split("element vertex ")[1].split()[0])
    return np.frombuffer(body, dtype=PLY_VERTEX, count=n)


@pytest.fixture(scope="package")
def server(tmp_path_factory):
    server = ServerProcess(tmp_path_factory.mktemp("formats-server")).start()
    yield server
    server.stop()


@pytest.fixture(scope="package")
def client(server):
    with httpx.Client(base_url=server.url, timeout=120) as c:
        yield c


@pytest.fixture(scope="package")
def mission(client, tmp_path_factory) -> dict:
    """A completed lab mission (robots a and b, 4 panoramas at W = 128) and what the server
    gives for it: {"id", "zip" (ZipFile, include=mcap,e57), "mcap", "e57" (paths),
    "decisions", "captures", "robot_names" (index to name), "ply" (vertices)}."""
    body = lab_mission("formats", max_panoramas=4)
    created = client.post("/api/missions", json=body).json()
    assert client.post(f"/api/missions/{created['id']}/start").status_code == 200
    wait_status(client, created["id"], {"completed"})
    mid = created["id"]
    response = client.get(f"/api/missions/{mid}/archive", params={"include": "mcap,e57"})
    assert response.status_code == 200, response.text
    zf = zipfile.ZipFile(io.BytesIO(response.content))
    assert zf.testzip() is None
    folder = tmp_path_factory.mktemp("downloads")
    files = {}
    for kind in ("mcap", "e57"):
        download = client.get(f"/api/missions/{mid}/mission.{kind}")
        assert download.status_code == 200, download.text
        files[kind] = folder / f"mission.{kind}"
        files[kind].write_bytes(download.content)
    import json

    manifest = json.loads(zf.read("manifest.json"))
    return {
        "id": mid,
        "zip": zf,
        **files,
        "decisions": client.get(f"/api/missions/{mid}/decisions").json(),
        "captures": json.loads(zf.read("captures.json")),
        # captures.json names a robot by its index (SPEC 2.4); the manifest has the names.
        "robot_names": {r["index"]: r["name"] for r in manifest["parameters"]["robots"]},
        "ply": read_ply(zf.read("pointcloud.ply")),
    }
