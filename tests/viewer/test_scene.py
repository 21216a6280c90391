"""The 3D view of a real server, opened as a browser does through /viewer/: each connection's
own scene on its frame's mission, its wire traffic, its panel and buttons, and the key."""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest
from live_server import lab_mission, wait_status

from server.api.inprocess import InProcessServer
from server.viewer import layers
from server.viewer.layers import DIRECTION_COLORS
from tests.viewer.conftest import ViewerClient

LAB = lab_mission("scene", panorama_width=256, max_panoramas=4)


def newest_view(live, mission_id: int, timeout_s: float = 30.0):
    """The most recently connected view of the mission, once it is drawn."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        views = sorted(live.viewer.views.items())
        mine = [v for _, v in views if v.selected == mission_id]
        if mine and live.viewer.wait_idle(mission_id, 1.0):
            return mine[-1]
        time.sleep(0.05)
    raise AssertionError(f"no drawn view of mission {mission_id}")


@pytest.fixture(scope="module")
def mission(live, client) -> dict:
    created = client.post("/api/missions", json=LAB).json()
    assert client.post(f"/api/missions/{created['id']}/start").status_code == 200
    return wait_status(client, created["id"], {"completed"})


def cloud_names(client, mission_id: int) -> set[str]:
    panoramas = client.get(f"/api/missions/{mission_id}/panoramas").json()
    return {f"/clouds/{p['robot']}/{p['index']}" for p in panoramas}


def test_viser_listens_on_the_loopback_and_the_api_serves_its_page(live, client, mission):
    info = client.get("/api/viewer").json()
    assert info["enabled"] and info["port"] == live.viewer.port
    assert live.viewer.server.get_host() == "127.0.0.1"
    page = client.get(f"/viewer/missions/{mission['id']}/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "viser" in page.text.lower() and 'id="vantage-embed"' in page.text
    assert client.get("/viewer/missions/999/").status_code == 404


def test_scene_shows_the_mission(live, client, mission, open_view):
    wire = open_view(mission["id"])
    view = newest_view(live, mission["id"])
    drawing = view.drawing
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
    counts = [len(h.points) for h in drawing._clouds.values()]
    full = [drawing.clouds.get(p)[0] for p in drawing.snapshot.panoramas]
    union = np.unique(np.concatenate([drawing._voxels.voxel_keys(p) for p in full]))
    assert sum(counts) == len(union) < sum(len(p) for p in full)
    assert min(counts) > 100
    wire.settle(0.5)
    assert sorted(wire.names("PointCloudMessage")) == sorted(clouds)  # each cloud once


def test_two_frames_on_two_missions_each_show_their_own(live, client, mission, open_view):
    other = client.post("/api/missions", json={**LAB, "name": "other", "max_panoramas": 2})
    other = other.json()
    client.post(f"/api/missions/{other['id']}/start")
    wait_status(client, other["id"], {"completed"})
    first, second = open_view(mission["id"]), open_view(other["id"])
    view_a, view_b = newest_view(live, mission["id"]), newest_view(live, other["id"])
    assert view_a.drawing.mission_id == mission["id"]
    assert view_b.drawing.mission_id == other["id"]
    first.settle(0.5)
    second.settle(0.5)
    assert sorted(first.names("PointCloudMessage")) == sorted(cloud_names(client, mission["id"]))
    assert sorted(second.names("PointCloudMessage")) == sorted(cloud_names(client, other["id"]))
    # A change in one view (its layers) reaches only its own browser.
    before = len(second.messages)
    view_a.drawing.set_all_clouds(False)
    first.settle(0.5)
    assert len(second.messages) == before
    assert "SetSceneNodeVisibilityMessage" in {m[0] for m in first.messages}
    view_a.drawing.set_all_clouds(True)


def test_updates_change_visibility_and_never_resend_clouds(live, client, mission, open_view):
    wire = open_view(mission["id"])
    view = newest_view(live, mission["id"])
    clouds = cloud_names(client, mission["id"])
    wire.settle(0.5)
    start = len(wire.messages)
    view.drawing.set_all_clouds(False)
    view.set_ground("angle")
    deadline = time.monotonic() + 30
    while "/map/reward" not in view.drawing.node_names() and time.monotonic() < deadline:
        time.sleep(0.05)
    wire.settle(0.5)
    after = wire.messages[start:]
    assert not [m for m in after if m[0] == "PointCloudMessage"]
    hidden = {name for kind, name, _ in after if kind == "SetSceneNodeVisibilityMessage"}
    assert clouds <= hidden
    assert "/map/reward" in {name for kind, name, _ in after if kind == "ImageMessage"}


def test_wall_colours_toggle_between_directions_and_quality(live, client, mission, open_view):
    open_view(mission["id"])
    view = newest_view(live, mission["id"])
    assert view.drawing.visible["angle_marks"] and not view.drawing.visible["quality"]
    view.panel.wall_colours.value = "best image resolution so far"  # as the operator picks it
    view.set_wall_colours("quality")
    deadline = time.monotonic() + 30
    while "/map/quality" not in view.drawing.node_names() and time.monotonic() < deadline:
        time.sleep(0.05)
    quality = np.asarray(view.drawing._nodes["/map/quality"].image)
    colours = {tuple(p[:3]) for p in quality.reshape(-1, 4) if p[3]}
    assert colours and colours <= {(150, 150, 150), (220, 40, 40), (40, 170, 70)}
    assert not view.drawing._nodes["/map/angle_marks"].visible
    with pytest.raises(ValueError, match="directions or quality"):
        view.set_wall_colours("rainbow")


def test_clicks_show_a_panorama_and_a_candidate(live, client, mission, open_view):
    open_view(mission["id"])
    view = newest_view(live, mission["id"])
    panel = view.panel
    view._capture_clicked(0)
    first = view.drawing.snapshot.panoramas[0]
    assert panel.panorama_image.visible
    assert panel.panorama_image.image.shape[:2] == (first.height, first.width)
    assert f"#{first.index}" in panel.selection.content
    view.drawing.show_solo(first)
    whole = view.drawing.clouds.get(first)[0]
    assert len(view.drawing._solo.points) == len(whole)
    assert not any(view.drawing.cloud_visible(p.id) for p in view.drawing.snapshot.panoramas)
    view.drawing.show_solo(None)
    assert all(view.drawing.cloud_visible(p.id) for p in view.drawing.snapshot.panoramas)
    marks = layers.candidate_marks(list(view.drawing.snapshot.decisions), 1.0)
    chosen = [i for i in marks.info if i["status"] == "chosen"]
    assert chosen, "every latest decision with a goal shows its goal as chosen"
    view._candidate_clicked(chosen[0])
    text = panel.selection.content
    assert "chosen" in text and f"reward {chosen[0]['reward']:.1f} nats" in text


def test_buttons_act_on_the_frames_mission_and_follow_its_state(live, client, mission, open_view):
    fresh = client.post("/api/missions", json={**LAB, "name": "fresh"}).json()
    open_view(mission["id"])
    done_view = newest_view(live, mission["id"])
    open_view(fresh["id"])
    fresh_view = newest_view(live, fresh["id"])
    # A completed mission: every button disabled, and acting is refused.
    assert all(b.disabled for b in done_view.panel.actions.values())
    assert "Cannot start" in done_view.act("start")
    # A created one: start and stop enabled; stop acts on the frame's mission only.
    enabled = {a for a, b in fresh_view.panel.actions.items() if not b.disabled}
    assert enabled == {"start", "stop"}
    assert fresh_view.act("stop") == "Stop: done."
    assert client.get(f"/api/missions/{fresh['id']}").json()["status"] == "stopped"
    assert client.get(f"/api/missions/{mission['id']}").json()["status"] == "completed"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not fresh_view.panel.actions["stop"].disabled:
        time.sleep(0.05)
    assert all(b.disabled for b in fresh_view.panel.actions.values())


def test_coarser_cloud_detail_rebuilds_every_cloud_with_fewer_points(
    live, client, mission, open_view
):
    open_view(mission["id"])
    view = newest_view(live, mission["id"])
    names = set(view.drawing.node_names())
    fine = sum(len(h.points) for h in view.drawing._clouds.values())
    view.set_cloud_voxel(0.16)
    assert live.viewer.wait_idle(mission["id"], 60)
    coarse = sum(len(h.points) for h in view.drawing._clouds.values())
    assert set(view.drawing.node_names()) == names
    assert 0 < coarse < fine / 2


def test_a_running_mission_gains_clouds_without_resending_old_ones(live, client, open_view):
    body = {**LAB, "name": "growing", "max_panoramas": 6, "panorama_width": 128}
    created = client.post("/api/missions", json=body).json()
    open_view(created["id"])
    view = newest_view(live, created["id"])
    assert client.post(f"/api/missions/{created['id']}/start").status_code == 200
    seen: dict[int, object] = {}
    stored: list[int] = []
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        for pid, handle in list(view.drawing._clouds.items()):
            assert seen.setdefault(pid, handle) is handle  # added once, never replaced
        status = client.get(f"/api/missions/{created['id']}").json()["status"]
        if status == "completed" and live.viewer.wait_idle(created["id"], 30):
            # Two live robots may end the lab before the budget (the planner's stop rule
            # sees their captures in arrival order): every stored panorama has its cloud.
            listed = client.get(f"/api/missions/{created['id']}/panoramas").json()
            stored = [p["id"] for p in listed]
            if set(seen) == set(stored):
                break
        time.sleep(0.1)
    assert len(stored) >= 3, f"the mission ended too soon to show clouds arriving: {stored}"
    assert set(seen) == set(stored) == set(view.drawing._clouds), (sorted(seen), stored)


def test_with_a_key_the_view_needs_it_and_the_cookie_opens_it(tmp_path):
    keyed = InProcessServer(tmp_path, api_key="secret").start()
    try:
        headers = {"Authorization": "Bearer secret"}
        created = httpx.post(f"{keyed.url}/api/missions", json=LAB, headers=headers).json()
        page = f"{keyed.url}/viewer/missions/{created['id']}/"
        assert httpx.get(page).status_code == 401
        assert httpx.get(page, cookies={"vantage_key": "nope"}).status_code == 401
        login = httpx.post(f"{keyed.url}/api/session", json={"key": "secret"})
        assert login.status_code == 200
        assert httpx.get(page, cookies=login.cookies).status_code == 200
        # Without the key the socket closes with 4401 before any scene is sent.
        refused = ViewerClient(keyed.port, f"/viewer/missions/{created['id']}")
        refused._reader.join(10)
        assert refused.closed_code == 4401 and refused.messages == []
        # Dialled directly, viser's loopback port (no proxy token) shows nothing of it.
        direct = ViewerClient(keyed.viewer.port, f"/missions/{created['id']}")
        direct.settle(1.0)
        assert not keyed.viewer.views_of(created["id"])
        assert not direct.names("PointCloudMessage") and not direct.names("ImageMessage")
        direct.close()
        cookie = {"Cookie": "vantage_key=secret"}
        wire = ViewerClient(keyed.port, f"/viewer/missions/{created['id']}", cookie)
        view = newest_view(keyed, created["id"])
        assert view.actions_allowed and view.drawing.mission_id == created["id"]
        assert view.act("stop") == "Stop: done."
        wire.close()
    finally:
        keyed.stop()


def test_a_panorama_with_nothing_new_keeps_a_one_point_cloud(live, client, mission, open_view):
    """viser's client refuses an empty colour buffer ("Invalid color buffer length, got 0"),
    so a panorama whose voxels are all filled gets one point at its capture point's floor."""
    open_view(mission["id"])
    view = newest_view(live, mission["id"])
    drawing = view.drawing
    panorama = drawing.snapshot.panoramas[-1]
    drawing._clouds.pop(panorama.id).remove()  # its voxels stay filled: nothing is new
    assert drawing.add_cloud(panorama)
    handle = drawing._clouds[panorama.id]
    assert len(handle.points) == 1 and np.asarray(handle.colors).shape == (1, 3)
