"""`goal_failed` on a real server: the goal is released and planned again; stale ids are ignored."""

from __future__ import annotations

import asyncio
import math

import httpx
import websockets

from server.robots import protocol
from server.robots.client import SimulatedDriver
from server.worlds.world import load_world


async def next_goal(ws) -> protocol.Goal:
    while True:
        message = protocol.parse_server_text(await asyncio.wait_for(ws.recv(), 60))
        assert not isinstance(message, protocol.Error | protocol.Stop), message
        if isinstance(message, protocol.Goal):
            return message


def test_goal_failed_releases_the_goal_and_plans_away_from_it(vantage_server):
    lab = load_world("lab")
    server = vantage_server
    with httpx.Client(base_url=server.url, timeout=60) as client:
        drive_and_fail(server, client, lab)


def drive_and_fail(server, client, lab) -> None:
    body = {
        "name": "goal failed",
        "world": "lab",
        "planner": "angle",
        "robots": [{"name": "field", "kind": "remote", "start": list(lab.starts[0])}],
        "panorama_width": 64,
        "max_panoramas": 6,
    }
    created = client.post("/api/missions", json=body).json()
    mid, token = created["id"], created["robots"][0]["token"]

    async def robot():
        url = f"{server.ws_url}/api/robots/connect"
        async with websockets.connect(url, max_size=None) as ws:
            await ws.send(protocol.encode_text(protocol.Hello(protocol=1, token=token)))
            welcome = protocol.parse_server_text(await ws.recv())
            driver = SimulatedDriver(lab, welcome.panorama_width)
            await driver.start(welcome.pose)
            (await asyncio.to_thread(client.post, f"/api/missions/{mid}/start")).raise_for_status()
            first = await next_goal(ws)
            await ws.send((await driver.capture()).frame(0))
            planned = await next_goal(ws)
            # A failure of an older goal changes nothing: no new goal, no error.
            stale = protocol.GoalFailed(goal_id=first.goal_id, reason="old news")
            await ws.send(protocol.encode_text(stale))
            failed = protocol.GoalFailed(goal_id=planned.goal_id, reason="Nav2 aborted it")
            await ws.send(protocol.encode_text(failed))
            replanned = await next_goal(ws)
            mission = (await asyncio.to_thread(client.get, f"/api/missions/{mid}")).json()
            return planned, replanned, mission

    planned, replanned, mission = asyncio.run(asyncio.wait_for(robot(), 120))
    assert replanned.goal_id == planned.goal_id + 1  # the stale failure made no goal
    assert math.dist((planned.x, planned.y), (replanned.x, replanned.y)) >= 1.0 - 1e-9
    assert mission["status"] == "running" and mission["robots"][0]["state"] == "driving"
    assert mission["robots"][0]["goal"] == [replanned.x, replanned.y]
    assert client.post(f"/api/missions/{mid}/stop").status_code == 200
