"""A panorama in flight when the operator pauses may fill the budget: the mission completes.

Found while measuring the live archive size: pausing while a mission's last panorama
arrived ended the mission `failed` ("mission is paused: cannot go to completed").
"""

from __future__ import annotations

import asyncio

import httpx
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


def test_two_robots_ending_the_mission_at_once_end_it_once(tmp_path):
    """Found on the lab with two simulated robots: one robot's last upload and its
    teammate's hold both ended the mission, and the second end failed that robot's
    connection ("mission is completed: cannot go to completed")."""
    from server.api.inprocess import InProcessServer
    from server.missions.states import MissionStatus

    live = InProcessServer(tmp_path).start()
    try:
        with httpx.Client(base_url=live.url, timeout=30) as http:
            body = {"name": "two ends", "world": "lab", "planner": "angle",
                    "robots": [{"name": "field", "kind": "remote"}]}  # fmt: skip
            mid = http.post("/api/missions", json=body).json()["id"]
            assert http.post(f"/api/missions/{mid}/start").status_code == 200
            runner = live.app.state.service.runners[mid]

            async def both():
                done = MissionStatus.COMPLETED
                return await asyncio.gather(
                    runner.finish(done, "budget reached"),
                    runner.finish(done, "best reward below threshold"),
                    return_exceptions=True,
                )

            ends = asyncio.run_coroutine_threadsafe(both(), runner._loop).result(30)
            assert ends == [None, None], ends
            mission = http.get(f"/api/missions/{mid}").json()
            assert (mission["status"], mission["termination"]) == ("completed", "budget reached")
    finally:
        live.stop()
