"""SPEC 2.5 end to end over plain HTTP: create, start, complete, panoramas, archive, events."""

from __future__ import annotations

import asyncio
import hashlib
import io
import json
import zipfile

import numpy as np
import websockets
from live_server import lab_mission, wait_status
from PIL import Image

LAB = lab_mission("lab run", "alpha", "bravo", panorama_width=256, max_panoramas=5)


def test_mission_flow_end_to_end(client, server):
    assert client.get("/api/health").json()["status"] == "ok"
    worlds = {w["name"] for w in client.get("/api/worlds").json()}
    assert {"hallway", "office", "lab"} <= worlds

    created = client.post("/api/missions", json=LAB)
    assert created.status_code == 201, created.text
    mission = created.json()
    assert mission["status"] == "created"
    assert [r["name"] for r in mission["robots"]] == ["alpha", "bravo"]
    assert all(len(r["token"]) >= 20 for r in mission["robots"])
    mid = mission["id"]

    events: list[dict] = []

    async def listen():
        async with websockets.connect(f"{server.ws_url}/api/missions/{mid}/events") as ws:
            async for raw in ws:
                events.append(json.loads(raw))
                if events[-1]["type"] == "status" and events[-1]["data"]["status"] in (
                    "completed",
                    "failed",
                ):
                    return

    async def run():
        listener = asyncio.create_task(listen())
        await asyncio.sleep(0.3)
        started = await asyncio.to_thread(client.post, f"/api/missions/{mid}/start")
        assert started.status_code == 200 and started.json()["status"] == "running"
        await asyncio.wait_for(listener, 90)

    asyncio.run(run())
    done = wait_status(client, mid, {"completed"})
    assert done["termination"] == "panorama budget reached"
    assert done["panorama_count"] == 5
    assert 5.0 < done["area_covered_m2"] < 25.0  # the lab is 5 x 5 m
    for robot in done["robots"]:  # each robot's first panorama is taken where it starts
        assert (robot["travelled_m"] > 0.3) == (robot["panoramas"] > 1), robot
    kinds = {e["type"] for e in events}
    assert {"status", "panorama", "decision", "progress"} <= kinds
    progress = [e["data"] for e in events if e["type"] == "progress"]
    assert [p["panorama_count"] for p in progress] == sorted(p["panorama_count"] for p in progress)
    assert progress[-1]["area_covered_m2"] == done["area_covered_m2"]
    assert sum(e["type"] == "panorama" for e in events) == 5

    panoramas = client.get(f"/api/missions/{mid}/panoramas").json()
    assert len(panoramas) == 5
    assert {p["robot"] for p in panoramas} == {"alpha", "bravo"}
    first = panoramas[0]
    assert (first["width"], first["height"]) == (256, 34)
    color = client.get(f"/api/panoramas/{first['id']}/color.png")
    depth = client.get(f"/api/panoramas/{first['id']}/depth.png")
    assert color.headers["content-type"] == "image/png"
    assert Image.open(io.BytesIO(color.content)).size == (256, 34)
    depth_mm = np.asarray(Image.open(io.BytesIO(depth.content)))
    assert depth_mm.shape == (34, 256) and depth_mm.max() > 500

    decisions = client.get(f"/api/missions/{mid}/decisions").json()
    assert decisions and all(d["robot"] in ("alpha", "bravo") for d in decisions)
    assert all("candidates" in d and "goal" in d for d in decisions)

    archive = client.get(f"/api/missions/{mid}/archive")
    assert archive.status_code == 200
    zf = zipfile.ZipFile(io.BytesIO(archive.content))
    assert zf.testzip() is None
    names = set(zf.namelist())
    for name in (
        "manifest.json",
        "captures.json",
        "metrics.json",
        "map/map.yaml",
        "map/map.pgm",
        "map/layers.npy",
        "pointcloud.ply",
    ):
        assert name in names
    for p in panoramas:
        stem = f"panoramas/{p['robot']}/{p['index']}"
        assert {f"{stem}_color.png", f"{stem}_depth.png", f"{stem}.json"} <= names
        meta = json.loads(zf.read(f"{stem}.json"))
        assert meta["depth_scale"] == 1000 and meta["depth_kind"] == "range"
    manifest = json.loads(zf.read("manifest.json"))
    assert manifest["parameters"]["planner"] == "angle"
    assert set(manifest["files"]) == names - {"manifest.json"}
    for name, entry in manifest["files"].items():
        assert hashlib.sha256(zf.read(name)).hexdigest() == entry["sha256"]
    captures = json.loads(zf.read("captures.json"))
    assert captures["world"] == "lab" and captures["termination"] == "panorama budget reached"
    assert len(captures["captures"]) == 5
    assert set(captures) == {"world", "planner", "seed", "start", "captures", "termination"}
    assert all(set(c) == {"robot", "index", "x", "y", "yaw", "t"} for c in captures["captures"])
    names = {r["index"]: r["name"] for r in manifest["parameters"]["robots"]}
    assert {names[c["robot"]] for c in captures["captures"]} <= {p["robot"] for p in panoramas}
    layers = np.load(io.BytesIO(zf.read("map/layers.npy")))
    assert layers.shape[0] == 4
    ply = zf.read("pointcloud.ply")
    header, body = ply.split(b"end_header\n", 1)
    count = int(header.split(b"element vertex ")[1].split(b"\n")[0])
    assert b"binary_little_endian" in header and count > 1000 and len(body) == 15 * count


def test_illegal_transitions_are_409(client):
    mid = client.post("/api/missions", json={**LAB, "max_panoramas": 3}).json()["id"]
    for action in ("pause", "resume"):
        r = client.post(f"/api/missions/{mid}/{action}")
        assert r.status_code == 409 and "created" in r.json()["detail"]
    assert client.post(f"/api/missions/{mid}/start").status_code == 200
    assert client.post(f"/api/missions/{mid}/start").status_code in (409,)
    r = client.post(f"/api/missions/{mid}/pause")
    if r.status_code == 200:  # it may already have finished its three panoramas
        assert client.post(f"/api/missions/{mid}/pause").status_code == 409
        assert client.post(f"/api/missions/{mid}/resume").status_code == 200
    wait_status(client, mid, {"completed"})
    for action in ("start", "pause", "resume", "stop"):
        assert client.post(f"/api/missions/{mid}/{action}").status_code == 409
    assert client.post("/api/missions/999/start").status_code == 404


def test_stop_is_final_with_operator_reason(client):
    body = {**LAB, "max_panoramas": None}
    mid = client.post("/api/missions", json=body).json()["id"]
    assert client.post(f"/api/missions/{mid}/start").status_code == 200
    assert client.post(f"/api/missions/{mid}/stop").json()["status"] == "stopped"
    mission = client.get(f"/api/missions/{mid}").json()
    assert mission["status"] == "stopped" and mission["termination"] == "operator stop"
    assert all(r["state"] == "stopped" for r in mission["robots"])
    created = client.post("/api/missions", json=body).json()["id"]
    assert client.post(f"/api/missions/{created}/stop").json()["status"] == "stopped"
