"""The console's live archive size (`GET /api/missions/{id}/archive/size`) against the
archive itself: a real server, two simulated robots on the office, paused at several panorama
counts so that the estimate and the streamed zip are of the same panoramas.

The issue's target is an estimate within 5 % at every count and any width; the archive is
counted member by member (server/missions/live_archive.py), so it is in fact within a few
bytes, and the extras (MCAP and E57) within 1 %. The estimate is asked before the archive is
streamed: streaming builds the extras' files, which the estimate would then just measure.
"""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest
from live_server import wait_status

TARGET = 0.05
COUNTS = (1, 3, 5)
"""Panorama counts to pause at (at least), well before the office's end (two robots take
20 or more): a pause while the last panorama ends a mission can fail it ("mission is
paused: cannot go to completed", server/missions/live.py), as it did on the lab."""


def _mission(client: httpx.Client, width: int) -> int:
    body = {
        "name": f"archive size W={width}",
        "world": "office",
        "planner": "angle",
        "robots": [{"name": "a", "kind": "sim"}, {"name": "b", "kind": "sim"}],
        "panorama_width": width,
        "max_panoramas": 30,
        "seed": 0,
    }
    created = client.post("/api/missions", json=body)
    assert created.status_code == 201, created.text
    return created.json()["id"]


def _panoramas(client: httpx.Client, mid: int) -> list[int]:
    return [p["id"] for p in client.get(f"/api/missions/{mid}/panoramas").json()]


def _paused_at(client: httpx.Client, mid: int, at_least: int) -> list[int]:
    """Run until the mission holds at_least panoramas (or ends), pause; its panoramas."""
    deadline = time.monotonic() + 120
    while len(_panoramas(client, mid)) < at_least:
        status = client.get(f"/api/missions/{mid}").json()["status"]
        if status in ("completed", "failed", "stopped"):
            break
        assert time.monotonic() < deadline, f"mission {mid} stuck below {at_least} panoramas"
        time.sleep(0.05)
    if client.post(f"/api/missions/{mid}/pause").status_code == 200:
        wait_status(client, mid, {"paused"})
    return _settled(client, mid)


def _settled(client: httpx.Client, mid: int, quiet_s: float = 1.5) -> list[int]:
    """The mission's panoramas once none has arrived for quiet_s: a robot that uploaded
    just before the pause still has its panorama stored (server/missions/states.py)."""
    deadline = time.monotonic() + 60
    last, since = _panoramas(client, mid), time.monotonic()
    while time.monotonic() - since < quiet_s:
        assert time.monotonic() < deadline, f"mission {mid} still gaining panoramas while paused"
        time.sleep(0.1)
        now = _panoramas(client, mid)
        if now != last:
            last, since = now, time.monotonic()
    return last


def _compare(client: httpx.Client, mid: int) -> dict:
    """{include: (estimate, streamed bytes)} at one panorama count; the count must not
    change while they are taken (a late upload: settle and take them again)."""
    for _ in range(3):
        before = _settled(client, mid)
        compared = _compare_once(client, mid)
        if _panoramas(client, mid) == before:
            return compared
    raise AssertionError(f"mission {mid}: panoramas kept arriving while paused")


def _compare_once(client: httpx.Client, mid: int) -> dict:
    url = f"/api/missions/{mid}/archive"
    estimates = {}
    for include in ("", "mcap,e57"):
        start = time.perf_counter()
        size = client.get(f"{url}/size", params={"include": include})
        assert size.status_code == 200, size.text
        estimates[include] = size.json()
        print(f"  size?include={include}: {time.perf_counter() - start:.3f} s")
    streamed = {
        include: len(client.get(url, params={"include": include}).content) for include in estimates
    }
    out = {}
    for include, size in estimates.items():
        exact = client.get(f"/api/missions/{mid}").json()["status"] == "completed"
        assert size["exact"] is exact, size
        out[include] = (size["bytes"], streamed[include])
    return out


@pytest.mark.parametrize("width", [128, 512])
def test_the_live_estimate_is_within_5_percent_at_every_count(start_server, width):
    server = start_server()
    with httpx.Client(base_url=server.url, timeout=120) as client:
        mid = _mission(client, width)
        assert client.post(f"/api/missions/{mid}/start").status_code == 200
        seen = []
        for target in COUNTS:
            n = len(_paused_at(client, mid, max([target, *(k + 1 for k in seen)])))
            for include, (estimate, real) in _compare(client, mid).items():
                error = estimate / real - 1
                print(f"W={width} n={n} include={include or '-'}: {estimate} vs {real} "
                      f"({error:+.4f})")  # fmt: skip
                assert abs(error) < TARGET, (width, n, include, estimate, real)
            seen.append(n)
            if client.post(f"/api/missions/{mid}/resume").status_code != 200:
                break  # it ended: the last comparison was the exact count
        assert len(set(seen)) >= 2, f"compared at one panorama count only: {seen}"


def test_the_estimate_survives_a_restart_and_the_end_is_exact(start_server):
    server = start_server()
    with httpx.Client(base_url=server.url, timeout=120) as client:
        mid = _mission(client, 128)
        assert client.post(f"/api/missions/{mid}/start").status_code == 200
        n = len(_paused_at(client, mid, 3))
        before = client.get(f"/api/missions/{mid}/archive/size").json()
        assert before["exact"] is False
    server.stop()
    server = start_server(data_dir=server.data_dir)  # nothing in memory: rebuilt from storage
    with httpx.Client(base_url=server.url, timeout=120) as client:
        assert client.get(f"/api/missions/{mid}").json()["status"] == "paused"
        assert len(_panoramas(client, mid)) == n
        after = client.get(f"/api/missions/{mid}/archive/size").json()
        real = len(client.get(f"/api/missions/{mid}/archive").content)
        # The same panoramas; only metrics.json's figures may differ by a digit or two.
        assert abs(after["bytes"] - before["bytes"]) < 64, (before, after)
        assert abs(after["bytes"] / real - 1) < TARGET, (after, real)
        assert client.post(f"/api/missions/{mid}/stop").status_code == 200
        wait_status(client, mid, {"stopped", "completed"})
        exact = client.get(f"/api/missions/{mid}/archive/size").json()
        assert exact == {"bytes": len(client.get(f"/api/missions/{mid}/archive").content),
                         "exact": True}  # fmt: skip
        bad = client.get(f"/api/missions/{mid}/archive/size", params={"include": "mcap,pdf"})
        assert bad.status_code == 422 and "'pdf'" in bad.json()["detail"], bad.text


def test_merged_voxel_keys_are_the_sorted_union():
    from server.missions.live_archive import merged

    rng = np.random.default_rng(0)
    for _ in range(300):
        a, b = (np.unique(rng.integers(-40, 40, rng.integers(0, 40))) for _ in range(2))
        assert np.array_equal(merged(a, b), np.union1d(a, b)), (a, b)
