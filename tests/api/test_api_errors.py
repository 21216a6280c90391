"""Bad input is a 4xx with a JSON message, never a 500 (SPEC 2.5)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

GOOD = {
    "name": "m",
    "world": "lab",
    "planner": "angle",
    "robots": [{"name": "a", "kind": "sim"}],
    "panorama_width": 256,
    "max_panoramas": 2,
}
MAP_YAML = (
    "image: room.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def room_pgm(size: int = 80) -> bytes:
    grey = np.zeros((size, size), dtype=np.uint8)
    grey[2:-2, 2:-2] = 254
    buf = io.BytesIO()
    Image.fromarray(grey).save(buf, format="PPM")  # greyscale: binary PGM (P5)
    return buf.getvalue()


def assert_message(response, status: int, *words: str) -> None:
    assert response.status_code == status, response.text
    detail = response.json()["detail"]
    assert isinstance(detail, str) and detail
    for word in words:
        assert word.lower() in detail.lower(), detail


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"world": "atlantis"}, ["unknown world", "lab"]),
        ({"planner": "greedy"}, ["unknown planner"]),
        ({"planner": "augmented-frontier"}, ["augmented-frontier", "live"]),
        ({"robots": []}, ["robots"]),
        ({"robots": [{"name": "a"}, {"name": "a"}]}, ["unique"]),
        ({"robots": [{"name": "a", "kind": "drone"}]}, ["kind"]),
        ({"robots": [{"name": "a", "start": [100.0, 100.0]}]}, ["outside the map"]),
        ({"robots": [{"name": "a", "start": [-2.65, -2.65]}]}, ["start 0"]),
        ({"panorama_width": 10}, ["panorama_width"]),
        ({"max_panoramas": 0}, ["max_panoramas"]),
        ({"surprise": 1}, ["surprise"]),
    ],
)
def test_bad_mission_bodies_are_422(client, change, words):
    assert_message(client.post("/api/missions", json={**GOOD, **change}), 422, *words)


def test_malformed_json_is_422(client):
    r = client.post(
        "/api/missions", content=b'{"name": ', headers={"content-type": "application/json"}
    )
    assert_message(r, 422, "JSON")
    r = client.post(
        "/api/missions", content=b"[1, 2]", headers={"content-type": "application/json"}
    )
    assert r.status_code == 422


def test_unknown_ids_are_404(client):
    assert_message(client.get("/api/missions/4242"), 404, "4242")
    assert_message(client.get("/api/missions/4242/panoramas"), 404)
    assert_message(client.get("/api/panoramas/4242/color.png"), 404)
    assert_message(client.get("/api/missions/4242/archive"), 404)
    assert client.get("/api/missions/abc").status_code == 422


def test_map_upload_and_mission_on_it(client):
    files = {"yaml": ("room.yaml", MAP_YAML), "image": ("room.pgm", room_pgm())}
    r = client.post("/api/maps", data={"name": "room"}, files=files)
    assert r.status_code == 201, r.text
    assert r.json()["id"] >= 1 and r.json()["rows"] == 80
    worlds = {w["name"]: w for w in client.get("/api/worlds").json()}
    assert worlds["room"]["kind"] == "uploaded"
    again = client.post("/api/maps", data={"name": "room"}, files=files)
    assert_message(again, 409, "exists")
    mission = client.post("/api/missions", json={**GOOD, "world": "room"})
    assert mission.status_code == 201, mission.text


def test_corrupt_pgm_is_422(client):
    files = {"yaml": ("x.yaml", MAP_YAML), "image": ("x.pgm", b"P5\n80 80\n255\n" + b"\0" * 10)}
    assert_message(client.post("/api/maps", data={"name": "broken"}, files=files), 422)
    files = {"yaml": ("x.yaml", "image: [unclosed"), "image": ("x.pgm", room_pgm())}
    assert_message(client.post("/api/maps", data={"name": "badyaml"}, files=files), 422)
    files = {"yaml": ("x.yaml", MAP_YAML), "image": ("x.pgm", room_pgm())}
    assert_message(client.post("/api/maps", data={"name": "../etc"}, files=files), 422, "name")
    assert client.post("/api/maps", data={"name": "nofiles"}).status_code == 422


def test_oversized_map_is_413(client):
    big = b"P5\n6000 6000\n255\n" + b"\xfe" * (6000 * 6000)
    files = {"yaml": ("x.yaml", MAP_YAML), "image": ("x.pgm", big)}
    assert_message(client.post("/api/maps", data={"name": "huge"}, files=files), 413, "limit")


def test_a_body_that_is_not_utf8_is_a_422_with_the_errors_shape(client):
    headers = {"Content-Type": "application/json"}
    response = client.post("/api/missions", content=b"t\\J\xef\xbfS\xe1>C", headers=headers)
    assert_message(response, 422, "malformed body")
    assert response.json()["errors"] == []


@pytest.mark.parametrize(
    ("path", "allowed"),
    [("/api/missions", "GET, POST"), ("/api/health", "GET"), ("/api/missions/1/start", "POST")],
)
def test_a_wrong_method_names_every_method_of_the_path(client, path, allowed):
    response = client.put(path)
    assert_message(response, 405, "method not allowed")
    assert response.headers["allow"] == allowed


def test_robots_beyond_the_default_starts_are_placed_and_too_many_are_named(client):
    """The lab has 2 default starts: 4 robots get them and 2 starts beside the first."""
    robots = [{"name": f"r{i}", "kind": "remote"} for i in range(4)]
    r = client.post("/api/missions", json={**GOOD, "robots": robots})
    assert r.status_code == 201, r.text
    starts = [
        robot["start"] for robot in client.get(f"/api/missions/{r.json()['id']}").json()["robots"]
    ]
    assert starts[:2] == [[-2.0, 0.0], [-2.0, 1.5]] and len(starts) == 4
    for i, a in enumerate(starts):
        for b in starts[:i]:
            assert np.hypot(a[0] - b[0], a[1] - b[1]) >= 1.0 - 1e-9
    many = [{"name": f"r{i}", "kind": "remote"} for i in range(32)]
    r = client.post("/api/missions", json={**GOOD, "robots": many})
    assert_message(r, 422, "starts fit", "not 32")


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [("world", "\x00", ("world", "pattern")), ("name", "a\x00b", ("name", "pattern"))],
)
def test_control_characters_in_a_mission_are_a_422(client, field, value, words):
    """Schemathesis found a NUL world name to be a 500 on PostgreSQL (text cannot hold NUL)."""
    assert_message(client.post("/api/missions", json={**GOOD, field: value}), 422, *words)
