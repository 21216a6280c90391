"""Out-of-range numbers and oversized maps are a 4xx with a message, never a 500: every path id
of the served schema, the mission body's numbers, and map images by their declared size."""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import zlib
from concurrent.futures import ThreadPoolExecutor
from urllib.parse import quote

import numpy as np
import pytest
import websockets
from test_api_errors import GOOD, MAP_YAML, assert_message, room_pgm

HUGE = 2**64
"""Past SQLite's integer range: used to overflow the driver (a 500)."""
MAP_LIMIT = "25000000"
"""The default VANTAGE_MAX_MAP_CELLS, as the refusal names it."""


def id_paths(openapi: dict) -> list[tuple[str, str]]:
    """(method, path template) of every HTTP route with an integer path parameter."""
    out = []
    for path, item in openapi["paths"].items():
        for method, operation in item.items():
            params = operation.get("parameters", [])
            if any(p["in"] == "path" and p["schema"].get("type") == "integer" for p in params):
                out.append((method, path))
    return out


def test_every_id_path_refuses_out_of_range_ids(client):
    routes = id_paths(client.get("/openapi.json").json())
    assert ("get", "/api/missions/{mission_id}") in routes
    assert ("get", "/api/panoramas/{panorama_id}/color.png") in routes
    for method, path in routes:
        for bad in (HUGE, 2**63, -1, 0):
            url = re.sub(r"\{\w+\}", str(bad), path)
            response = client.request(method.upper(), url)
            assert_message(response, 422, "_id")
        # The largest id SQLite can hold is a fine id: there is just no such mission.
        response = client.request(method.upper(), re.sub(r"\{\w+\}", str(2**63 - 1), path))
        assert response.status_code == 404, (path, response.text)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"seed": 2**70}, ["seed"]),
        ({"seed": -1}, ["seed"]),
        ({"panorama_width": HUGE}, ["panorama_width"]),
        ({"max_panoramas": HUGE}, ["max_panoramas"]),
        ({"robots": [{"name": "a", "start": [1e300, 0.0]}]}, ["start"]),
        ({"robots": [{"name": "a", "start": [0.0]}]}, ["start"]),
    ],
)
def test_out_of_range_mission_numbers_are_422(client, change, words):
    assert_message(client.post("/api/missions", json={**GOOD, **change}), 422, *words)


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_start_is_422(client, value):
    body = json.dumps({**GOOD, "robots": [{"name": "a", "start": [0.0, 0.0]}]})
    body = body.replace("[0.0, 0.0]", f"[{value}, 0.0]")
    r = client.post("/api/missions", content=body, headers={"content-type": "application/json"})
    assert_message(r, 422, "start")


def test_largest_seed_is_accepted(client):
    r = client.post("/api/missions", json={**GOOD, "seed": 2**31 - 1})
    assert r.status_code == 201, r.text
    assert client.get(f"/api/missions/{r.json()['id']}").json()["seed"] == 2**31 - 1


def png_header(width: int, height: int) -> bytes:
    """A PNG that declares width x height greyscale pixels (and carries almost none)."""
    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    chunk = b"IHDR" + ihdr
    crc = zlib.crc32(chunk).to_bytes(4, "big")
    return b"\x89PNG\r\n\x1a\n" + len(ihdr).to_bytes(4, "big") + chunk + crc


@pytest.mark.parametrize(
    "image",
    [
        b"P5\n20000 20000\n255\n" + b"\xfe" * 1000,
        b"P5\n# made by hand\n20000\n20000\n255\n" + b"\xfe" * 1000,
        png_header(20000, 20000),
        png_header(5001, 5000),  # just over: 25,005,000 cells
    ],
)
def test_declared_huge_map_image_is_413_before_decoding(client, image):
    files = {"yaml": ("x.yaml", MAP_YAML), "image": ("x.pgm", image)}
    r = client.post("/api/maps", data={"name": "bomb"}, files=files)
    assert_message(r, 413, "limit", MAP_LIMIT)


def test_map_without_free_cells_is_422(client):
    solid = np.zeros((40, 40), dtype=np.uint8).tobytes()
    files = {"yaml": ("x.yaml", MAP_YAML), "image": ("x.pgm", b"P5\n40 40\n255\n" + solid)}
    r = client.post("/api/maps", data={"name": "solid"}, files=files)
    assert_message(r, 422, "no free cells")
    names = [w["name"] for w in client.get("/api/worlds").json()]
    assert "solid" not in names


@pytest.mark.parametrize(
    "yaml",
    [
        "image: a.pgm\nresolution: 0.05\norigin: [1e300, 0.0, 0.0]\n",
        "image: a.pgm\nresolution: 0.05\norigin: [0.0, -2e6, 0.0]\n",
    ],
)
def test_map_far_from_the_origin_is_422(client, yaml):
    files = {"yaml": ("a.yaml", yaml), "image": ("a.pgm", room_pgm())}
    assert_message(client.post("/api/maps", data={"name": "far"}, files=files), 422, "within")


@pytest.mark.parametrize("resolution", ["1e300", "0.000001"])
def test_map_at_a_resolution_no_floor_plan_has_is_422(client, resolution):
    yaml = f"image: a.pgm\nresolution: {resolution}\norigin: [0.0, 0.0, 0.0]\n"
    files = {"yaml": ("a.yaml", yaml), "image": ("a.pgm", room_pgm())}
    r = client.post("/api/maps", data={"name": "fine"}, files=files)
    assert_message(r, 422, "m per pixel is outside 0.001-1")


def test_same_map_name_uploaded_twice_at_once_is_one_201_and_one_409(client):
    files = {"yaml": ("room.yaml", MAP_YAML), "image": ("room.pgm", room_pgm(200))}

    def upload(_):
        return client.post("/api/maps", data={"name": "twice"}, files=files).status_code

    with ThreadPoolExecutor(2) as pool:
        statuses = sorted(pool.map(upload, range(2)))
    assert statuses == [201, 409]


def _stream_close(url: str):
    """The close frame an operator's event stream at url ends with (it sends nothing first)."""

    async def attempt():
        async with websockets.connect(url) as ws:
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await asyncio.wait_for(ws.recv(), 10)
            return closed.value.rcvd

    return asyncio.run(attempt())


@pytest.mark.parametrize("after", ["x", "-1", "1e3", "1.5", str(HUGE), "\u00b2", "9" * 40])
def test_a_bad_after_closes_the_event_stream_with_the_reason(server, client, after):
    mid = client.post("/api/missions", json={**GOOD, "name": f"after {after}"}).json()["id"]
    rcvd = _stream_close(f"{server.ws_url}/api/missions/{mid}/events?after={quote(after)}")
    assert rcvd.code == 4400
    assert rcvd.reason == "?after= must be an event id: an integer from 0 to 2^63 - 1"


@pytest.mark.parametrize("mission", ["abc", "0", "-1", str(2**63), "9" * 40, "1.5"])
def test_an_event_stream_for_a_mission_id_that_cannot_be_one_closes_with_the_reason(
    server, mission
):
    """2^63 reached the database driver (OverflowError, a traceback and a reasonless 1000);
    "abc" was a bare 403 at the handshake."""
    rcvd = _stream_close(f"{server.ws_url}/api/missions/{quote(mission)}/events")
    assert rcvd.code == 4400
    assert rcvd.reason.endswith("a mission id is an integer from 1 to 2^63 - 1")
    assert rcvd.reason.startswith(f"no mission {mission[:40]!r}")


def test_an_event_stream_for_a_mission_there_is_not_closes_4404(server):
    rcvd = _stream_close(f"{server.ws_url}/api/missions/{2**63 - 1}/events")
    assert (rcvd.code, rcvd.reason) == (4404, f"no mission {2**63 - 1}")


def test_a_good_after_replays_the_events_after_it(server, client):
    mid = client.post("/api/missions", json={**GOOD, "name": "after ok"}).json()["id"]

    async def replay(after: str) -> list[int]:
        url = f"{server.ws_url}/api/missions/{mid}/events?after={after}"
        ids = []
        async with websockets.connect(url) as ws:
            with contextlib.suppress(TimeoutError):
                while True:
                    ids.append(json.loads(await asyncio.wait_for(ws.recv(), 1.5))["id"])
        return ids

    every = asyncio.run(replay(""))
    assert every and asyncio.run(replay(str(every[0]))) == every[1:]
    assert asyncio.run(replay(str(2**63 - 1))) == []
