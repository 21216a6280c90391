"""The viser scene of a real server: its nodes after a mission, its wire traffic, its GUI."""

from __future__ import annotations

import asyncio
import time

import httpx
import msgspec.msgpack
import numpy as np
import pytest
import viser
import websockets
import zstandard
from live_server import lab_mission, wait_status

from server.api.inprocess import InProcessServer
from server.viewer import layers
from server.viewer.layers import DIRECTION_COLORS

LAB = lab_mission("scene", panorama_width=256, max_panoramas=4)


@pytest.fixture(scope="module")
def mission(live, client) -> dict:
    created = client.post("/api/missions", json=LAB).json()
    assert client.post(f"/api/missions/{created['id']}/start").status_code == 200
    done = wait_status(client, created["id"], {"completed"})
    live.viewer.select(done["id"])
    assert live.viewer.wait_idle(60)
    return done


def cloud_names(client, mission_id: int) -> set[str]:
    panoramas = client.get(f"/api/missions/{mission_id}/panoramas").json()
    return {f"/clouds/{p['robot']}/{p['index']}" for p in panoramas}


def test_viewer_port_serves_the_viser_client(live, client):
    info = client.get("/api/viewer").json()
    assert info == {"enabled": True, "port": live.viewer.port}
    assert info["port"] not in (0, live.port)
    page = httpx.get(f"http://127.0.0.1:{info['port']}/", timeout=10)
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]


def test_scene_shows_the_mission(live, client, mission):
    drawing = live.viewer.drawing
    clouds = cloud_names(client, mission["id"])
    assert len(clouds) == 4
    fixed = {
        "/captures",
        "/goals/candidates",
        "/map/angle_marks",
        "/map/explored",
        "/robots/labels/a",
        "/robots/labels/b",
        "/robots/paths",
        "/robots/poses",
    }
    assert set(drawing.node_names()) == fixed | clouds
    nodes = drawing._nodes
    assert len(nodes["/captures"].batched_positions) == 4
    assert len(nodes["/robots/poses"].batched_positions) == 2
    decisions = client.get(f"/api/missions/{mission['id']}/decisions").json()
    latest = {d["robot"]: d for d in decisions}
    shown = sum(len(d["candidates"]) for d in latest.values())
    assert len(nodes["/goals/candidates"].batched_positions) == shown
    marks = np.asarray(nodes["/map/angle_marks"].image)
    colors = {tuple(p[:3]) for p in marks.reshape(-1, 4) if p[3]}
    assert colors == {tuple(c) for c in DIRECTION_COLORS}  # walls seen from every side
    # The clouds together hold each voxel of the panoramas' clouds once; each adds some.
    counts = [len(h.points) for h in drawing._clouds.values()]
    full = [drawing.clouds.get(p)[0] for p in drawing.snapshot.panoramas]
    union = np.unique(np.concatenate([drawing._voxels.voxel_keys(p) for p in full]))
    assert sum(counts) == len(union) < sum(len(p) for p in full)
    assert min(counts) > 100
    lowest = min(float(np.asarray(h.points)[:, 2].min()) for h in drawing._clouds.values())
    assert lowest > 0.05  # the floor is the ground image's, not the clouds'


async def scene_messages(port: int, action, settle_s: float = 1.0) -> tuple[list, list]:
    """(backlog, after): (type, name, visible) of the messages a real client receives
    before and after `action` runs."""
    decompress = zstandard.ZstdDecompressor()
    subprotocol = f"viser-v{viser.__version__}"
    backlog, after = [], []
    async with websockets.connect(
        f"ws://127.0.0.1:{port}", subprotocols=[subprotocol], max_size=None
    ) as ws:

        async def read(into: list, seconds: float) -> None:
            deadline = time.monotonic() + seconds
            while (left := deadline - time.monotonic()) > 0:
                try:
                    raw = await asyncio.wait_for(ws.recv(), left)
                except TimeoutError:
                    return
                size = int.from_bytes(raw[8:16], "little")
                inner = decompress.decompress(raw[16 : 16 + size])
                for m in msgspec.msgpack.decode(inner)["messages"]:
                    into.append((m["type"], m.get("name"), m.get("visible")))

        await read(backlog, settle_s)
        await asyncio.to_thread(action)
        await read(after, settle_s)
    return backlog, after


def test_updates_change_visibility_and_never_resend_clouds(live, client, mission):
    clouds = cloud_names(client, mission["id"])
    viewer = live.viewer

    def hide_clouds_and_show_reward():
        viewer.drawing.set_all_clouds(False)
        viewer.set_ground("angle")
        deadline = time.monotonic() + 30
        while "/map/reward" not in viewer.drawing.node_names() and time.monotonic() < deadline:
            time.sleep(0.05)

    backlog, after = asyncio.run(scene_messages(viewer.port, hide_clouds_and_show_reward))
    sent = [name for kind, name, _ in backlog if kind == "PointCloudMessage"]
    assert sorted(sent) == sorted(clouds)  # each cloud once, to a newly connected client
    assert not [m for m in after if m[0] == "PointCloudMessage"]
    hidden = {name for kind, name, visible in after if kind == "SetSceneNodeVisibilityMessage"}
    assert clouds <= hidden
    assert ("ImageMessage", "/map/reward", None) in [(k, n, None) for k, n, _ in after]
    viewer.set_ground(None)
    viewer.drawing.set_all_clouds(True)


def test_clicks_show_a_panorama_and_a_candidate(live, client, mission):
    viewer, panel = live.viewer, live.viewer.panel
    viewer._capture_clicked(0)
    first = viewer.drawing.snapshot.panoramas[0]
    assert panel.panorama_image.visible
    assert panel.panorama_image.image.shape[:2] == (first.height, first.width)
    assert f"#{first.index}" in panel.selection.content
    panel.this_cloud.value = False  # as if the operator unticked it
    viewer.drawing.set_cloud(first.id, panel.this_cloud.value)
    assert not viewer.drawing.cloud_visible(first.id)
    viewer.drawing.set_cloud(first.id, True)
    panel.solo.value = True  # only this panorama, whole: the other clouds hide
    viewer.drawing.show_solo(first)
    whole = viewer.drawing.clouds.get(first)[0]
    assert len(viewer.drawing._solo.points) == len(whole)
    assert not any(viewer.drawing.cloud_visible(p.id) for p in viewer.drawing.snapshot.panoramas)
    viewer.drawing.show_solo(None)
    assert "/clouds/solo" not in viewer.drawing.node_names()
    assert all(viewer.drawing.cloud_visible(p.id) for p in viewer.drawing.snapshot.panoramas)
    panel.solo.value = False
    shown = viewer.drawing._nodes["/goals/candidates"]
    marks = layers.candidate_marks(list(viewer.drawing.snapshot.decisions), 1.0)
    assert len(shown.batched_positions) == len(marks.info)
    chosen = [i for i in marks.info if i["status"] == "chosen"]
    assert chosen, "every latest decision with a goal shows its goal as chosen"
    for info in chosen:  # the chosen goal stands out: largest
        k = marks.info.index(info)
        assert shown.batched_scales[k] == max(shown.batched_scales)
    viewer._candidate_clicked(chosen[0])
    text = panel.selection.content
    assert "chosen" in text and f"reward {chosen[0]['reward']:.1f} nats" in text


def test_operator_actions_and_mission_switch(live, client, mission):
    viewer = live.viewer
    assert "Cannot start" in viewer.act("start")  # completed missions stay completed
    fresh = client.post("/api/missions", json={**LAB, "name": "fresh"}).json()
    viewer.select(fresh["id"])
    assert viewer.wait_idle(30)
    names = viewer.drawing.node_names()
    assert not [n for n in names if n.startswith("/clouds/")] and "/captures" not in names
    assert viewer.act("stop") == "Stop: done."
    assert client.get(f"/api/missions/{fresh['id']}").json()["status"] == "stopped"
    viewer.select(mission["id"])
    assert viewer.wait_idle(30)
    assert cloud_names(client, mission["id"]) <= set(viewer.drawing.node_names())


def test_coarser_cloud_detail_rebuilds_every_cloud_with_fewer_points(live, client, mission):
    viewer = live.viewer
    names = set(viewer.drawing.node_names())
    fine = sum(len(h.points) for h in viewer.drawing._clouds.values())
    viewer.set_cloud_voxel(0.16)
    assert viewer.wait_idle(60)
    coarse = sum(len(h.points) for h in viewer.drawing._clouds.values())
    assert set(viewer.drawing.node_names()) == names
    assert 0 < coarse < fine / 2
    assert all(h.point_size == 0.16 for h in viewer.drawing._clouds.values())
    viewer.set_cloud_voxel(0.08)
    assert viewer.wait_idle(60)


def test_a_running_mission_gains_clouds_without_resending_old_ones(live, client):
    viewer = live.viewer
    body = {**LAB, "name": "growing", "max_panoramas": 6, "panorama_width": 128}
    created = client.post("/api/missions", json=body).json()
    viewer.select(created["id"])
    assert client.post(f"/api/missions/{created['id']}/start").status_code == 200
    seen: dict[int, object] = {}
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        for pid, handle in list(viewer.drawing._clouds.items()):
            assert seen.setdefault(pid, handle) is handle  # added once, never replaced
        status = client.get(f"/api/missions/{created['id']}").json()["status"]
        if status == "completed" and viewer.wait_idle(30) and len(seen) == 6:
            break
        time.sleep(0.1)
    assert len(seen) == 6 and len(viewer.drawing._clouds) == 6
    assert all(viewer.drawing._clouds[pid] is handle for pid, handle in seen.items())


def test_with_an_api_key_the_viewer_has_no_operator_buttons(tmp_path):
    keyed = InProcessServer(tmp_path, api_key="secret").start()
    try:
        headers = {"Authorization": "Bearer secret"}
        created = httpx.post(f"{keyed.url}/api/missions", json=LAB, headers=headers).json()
        keyed.viewer.select(created["id"])
        assert not keyed.viewer.panel.actions.visible
        assert "API key" in keyed.viewer.act("start")
        status = httpx.get(f"{keyed.url}/api/missions/{created['id']}", headers=headers).json()
        assert status["status"] == "created"
    finally:
        keyed.stop()
