"""A panorama in flight when the operator pauses may fill the budget: the mission completes.

Found while measuring the live archive size: pausing while a mission's last panorama
arrived ended the mission `failed` ("mission is paused: cannot go to completed").
"""

from __future__ import annotations

import asyncio

import websockets
from live_server import wait_status

from server.robots import protocol
from server.robots.client import SimulatedDriver
from server.worlds.world import load_world

LAB = load_world("lab")


def test_the_last_panorama_after_a_pause_completes_the_mission(server, client):
    body = {
        "name": "pause race",
        "world": "lab",
        "planner": "angle",
        "panorama_width": 128,
        "max_panoramas": 1,
        "robots": [{"name": "field", "kind": "remote"}],
    }
    response = client.post("/api/missions", json=body)
    assert response.status_code == 201, response.text
    created = response.json()
    mid, token = created["id"], created["robots"][0]["token"]

    async def robot():
        async with websockets.connect(f"{server.ws_url}/api/robots/connect") as ws:
            await ws.send(protocol.encode_text(protocol.Hello(protocol=1, token=token)))
            welcome = protocol.parse_server_text(await ws.recv())
            driver = SimulatedDriver(LAB, welcome.panorama_width)
            await driver.start(welcome.pose)
            (await asyncio.to_thread(client.post, f"/api/missions/{mid}/start")).raise_for_status()
            while not isinstance(protocol.parse_server_text(await ws.recv()), protocol.Goal):
                pass
            # The robot is at its goal (the first is where it stands) and captures; the
            # operator pauses before the upload arrives.
            capture = await driver.capture()
            pause = await asyncio.to_thread(client.post, f"/api/missions/{mid}/pause")
            assert pause.status_code == 200, pause.text
            await ws.send(capture.frame(welcome.next_index))
            while True:
                message = protocol.parse_server_text(await asyncio.wait_for(ws.recv(), 30))
                if isinstance(message, protocol.Ack | protocol.Error):
                    return message

    answer = asyncio.run(asyncio.wait_for(robot(), 120))
    assert isinstance(answer, protocol.Ack), answer
    mission = wait_status(client, mid, {"completed", "failed"}, timeout_s=30)
    assert mission["status"] == "completed", mission.get("status_reason")
    assert client.get(f"/api/missions/{mid}/panoramas").json()[0]["index"] == 0
