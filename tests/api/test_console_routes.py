"""The console's extra routes on a real server: map previews, reward heat maps, archive sizes."""

from __future__ import annotations

import io

import numpy as np
import pytest
from live_server import lab_mission, wait_status
from PIL import Image

from server.missions.images import EXPLORED_FREE_GREY, FREE_GREY, OCCUPIED_GREY, UNKNOWN_GREY
from server.worlds.builtin import builtin_world

LAB = lab_mission("console")
GREYS = {EXPLORED_FREE_GREY, OCCUPIED_GREY, UNKNOWN_GREY}


def png(response) -> np.ndarray:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png"
    return np.asarray(Image.open(io.BytesIO(response.content)))


def detail(response, status: int) -> str:
    assert response.status_code == status, response.text
    message = response.json()["detail"]
    assert isinstance(message, str) and message
    return message


@pytest.fixture(scope="module")
def finished(client) -> dict:
    """A lab mission with three panoramas, completed."""
    mission = client.post("/api/missions", json=LAB).json()
    assert client.post(f"/api/missions/{mission['id']}/start").status_code == 200
    return wait_status(client, mission["id"], {"completed"})


def world_info(client, name: str) -> dict:
    return next(w for w in client.get("/api/worlds").json() if w["name"] == name)


def test_preview_is_the_ground_truth_with_row_0_on_top(client):
    info = world_info(client, "hallway")
    response = client.get("/api/worlds/hallway/preview.png")
    pixels = png(response)
    assert pixels.shape == (info["rows"], info["cols"])
    assert float(response.headers["X-Pixel-Metres"]) == info["resolution_m"]
    solid = builtin_world("hallway").solid
    assert np.array_equal(pixels, np.where(solid[::-1], OCCUPIED_GREY, FREE_GREY))
    # The documented frame: the start's pixel is free, the corner pixels are wall.
    (x, y), res, (ox, oy) = info["starts"][0], info["resolution_m"], info["origin"]
    c, r = int((x - ox) / res), info["rows"] - 1 - int((y - oy) / res)
    assert pixels[r, c] == FREE_GREY and pixels[0, 0] == OCCUPIED_GREY


def test_large_map_preview_is_downscaled_with_its_scale_in_a_header(client):
    grey = np.full((60, 5000), 254, dtype=np.uint8)
    grey[[0, -1], :] = 0
    grey[:, [0, -1]] = 0
    grey[:, 2500] = 0  # a one-cell wall must survive downscaling
    grey[20:40, 2500] = 254
    image = io.BytesIO()
    Image.fromarray(grey).save(image, format="PPM")
    yaml = "image: long.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\n"
    yaml += "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    files = {"yaml": ("long.yaml", yaml.encode()), "image": ("long.pgm", image.getvalue())}
    assert client.post("/api/maps", data={"name": "long"}, files=files).status_code == 201
    response = client.get("/api/worlds/long/preview.png")
    pixels = png(response)
    assert float(response.headers["X-Pixel-Metres"]) == pytest.approx(0.15)  # k = 3
    assert pixels.shape == (20, 1667)
    wall_col = 2500 // 3
    # Pixel rows are 3-cell blocks; blocks 7-12 (cells 21-38) lie wholly in the doorway.
    assert (pixels[:, wall_col] == OCCUPIED_GREY).sum() == 20 - 6
    assert (pixels[1:-1, wall_col + 1] == FREE_GREY).all()


def test_unknown_world_preview_is_404_json(client):
    assert "unknown world" in detail(client.get("/api/worlds/atlantis/preview.png"), 404)


def test_reward_map_needs_a_mission_with_a_map(client):
    assert "no mission" in detail(client.get("/api/missions/999999/reward.png"), 404)
    created = client.post("/api/missions", json={**LAB, "name": "idle"}).json()
    assert "no map yet" in detail(client.get(f"/api/missions/{created['id']}/reward.png"), 404)
    bad = client.get(f"/api/missions/{created['id']}/reward.png", params={"grid": "polar"})
    assert "grid" in detail(bad, 422)


def test_reward_map_colours_free_candidates_in_the_preview_frame(client, finished):
    mid = finished["id"]
    info = world_info(client, "lab")
    response = client.get(f"/api/missions/{mid}/reward.png")
    angle = png(response)
    assert angle.shape == (info["rows"], info["cols"], 3)
    assert response.headers["X-Reward-Grid"] == "angle"
    assert response.headers["X-Panoramas"] == "3"
    assert float(response.headers["X-Reward-Max"]) > 10.0
    grey = (angle[..., 0] == angle[..., 1]) & (angle[..., 1] == angle[..., 2])
    assert set(np.unique(angle[grey][:, 0])) <= GREYS
    coloured = ~grey
    assert coloured.sum() > 100
    # Colour only on cells the team knows to be free, never on ground-truth walls.
    solid_px = builtin_world("lab").solid[::-1]
    assert not (coloured & solid_px).any()

    occupancy = png(client.get(f"/api/missions/{mid}/reward.png", params={"grid": "occupancy"}))
    assert occupancy.shape == angle.shape
    assert not np.array_equal(occupancy, angle)
    again = client.get(f"/api/missions/{mid}/reward.png")
    assert again.content == response.content  # cached per mission and panorama count


def test_archive_size_is_exact_once_a_mission_is_over(client, finished):
    mid = finished["id"]
    size = client.get(f"/api/missions/{mid}/archive/size").json()
    assert size["exact"] is True
    assert size["bytes"] == len(client.get(f"/api/missions/{mid}/archive").content)


def test_archive_size_estimates_a_live_mission(client):
    created = client.post("/api/missions", json={**LAB, "name": "estimate"}).json()
    size = client.get(f"/api/missions/{created['id']}/archive/size").json()
    assert size["exact"] is False and 0 < size["bytes"] < 1_000_000
    assert "no mission" in detail(client.get("/api/missions/999999/archive/size"), 404)
    assert detail(client.get("/api/missions/nope/archive/size"), 422)


def test_quality_map_needs_a_mission_with_a_map(client):
    created = client.post("/api/missions", json={**LAB, "name": "no quality yet"}).json()
    assert "no map yet" in detail(client.get(f"/api/missions/{created['id']}/quality.png"), 404)
    empty = client.get(f"/api/missions/{created['id']}/quality").json()
    assert empty["panoramas"] == 0 and empty["share_seen_under_threshold"] is None
    assert "no mission" in detail(client.get("/api/missions/99999/quality"), 404)
    detail(client.get("/api/missions/0/quality.png"), 422)


def test_quality_map_colours_known_walls_in_the_preview_frame(client, finished):
    mission_id = finished["id"]
    summary = client.get(f"/api/missions/{mission_id}/quality").json()
    assert summary["panoramas"] == finished["panorama_count"] == 3
    assert 0 < summary["segments_seen"] <= summary["wall_segments"]
    share = summary["share_seen_under_threshold"]
    assert 0.0 <= share <= 1.0
    response = client.get(f"/api/missions/{mission_id}/quality.png")
    pixels = png(response)
    world = world_info(client, finished["world"])
    assert pixels.shape == (world["rows"], world["cols"], 3)
    assert response.headers["X-Panoramas"] == "3"
    assert float(response.headers["X-Share-Under"]) == share
    colours = {tuple(p) for p in pixels.reshape(-1, 3)}
    walls = {(220, 40, 40), (40, 170, 70), (150, 150, 150)}
    assert colours & walls and (40, 170, 70) in colours
    greys = {(g, g, g) for g in GREYS}
    assert colours <= walls | greys
