"""Durability and robot loss: kill -9 mid-mission, restart, resume; a robot that drops."""

from __future__ import annotations

import asyncio
import time

import httpx
import websockets
from live_server import lab_mission, wait_status

from server.robots import protocol
from server.robots.client import RobotClient, SimulatedDriver
from server.worlds.world import load_world

SLOW = {"VANTAGE_SIM_TIME_SCALE": "0.5"}


def wait_for(predicate, timeout_s=60.0, what="condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_kill_9_mid_mission_then_restart_and_resume(start_server, tmp_path):
    data = tmp_path / "durable"
    server = start_server(SLOW, data_dir=data)
    # The paper's planner: its short hops need more than 7 panoramas for the lab, where the
    # default planner can finish it with fewer and end the mission before the budget.
    body = lab_mission("durable", planner="paper", max_panoramas=7)
    with httpx.Client(base_url=server.url, timeout=30) as client:
        mid = client.post("/api/missions", json=body).json()["id"]
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        wait_for(
            lambda: client.get(f"/api/missions/{mid}").json()["panorama_count"] >= 3,
            what="three panoramas",
        )
        acked = client.get(f"/api/missions/{mid}/panoramas").json()
    server.kill()

    again = start_server(data_dir=data)
    with httpx.Client(base_url=again.url, timeout=30) as client:
        mission = client.get(f"/api/missions/{mid}").json()
        assert mission["status"] == "paused"
        assert all(r["state"] == "offline" for r in mission["robots"])
        stored = client.get(f"/api/missions/{mid}/panoramas").json()
        assert [p["id"] for p in stored[: len(acked)]] == [p["id"] for p in acked]
        for p in stored:
            assert client.get(p["color_url"]).status_code == 200
            assert client.get(p["depth_url"]).status_code == 200
        assert client.post(f"/api/missions/{mid}/start").status_code == 409
        assert client.post(f"/api/missions/{mid}/resume").json()["status"] == "running"
        done = wait_status(client, mid, {"completed"})
        assert done["panorama_count"] == 7
        final = client.get(f"/api/missions/{mid}/panoramas").json()
        per_robot = {}
        for p in final:
            per_robot.setdefault(p["robot"], []).append(p["index"])
        assert all(indices == list(range(len(indices))) for indices in per_robot.values())
        assert client.get(f"/api/missions/{mid}/archive").status_code == 200


def test_dropped_robot_is_lost_and_resumes_on_reconnect(start_server):
    server = start_server(SLOW)
    # The office, not the lab: alone, the simulated robot could map the whole lab (and so
    # complete the mission) before the dropped robot is back.
    body = {
        "name": "drop",
        "world": "office",
        "planner": "frontier",
        "panorama_width": 128,
        "max_panoramas": 6,
        "robots": [{"name": "sim1"}, {"name": "field", "kind": "remote"}],
    }
    with httpx.Client(base_url=server.url, timeout=30) as client:
        created = client.post("/api/missions", json=body).json()
        mid = created["id"]
        token = next(r["token"] for r in created["robots"] if r["name"] == "field")
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        url = f"{server.ws_url}/api/robots/connect"

        async def connect_and_drop():
            async with websockets.connect(url) as ws:
                hello = protocol.Hello(protocol=protocol.PROTOCOL_VERSION, token=token)
                await ws.send(protocol.encode_text(hello))
                welcome = protocol.parse_server_text(await ws.recv())
                assert isinstance(welcome, protocol.Welcome) and welcome.robot == "field"
                while not isinstance(
                    goal := protocol.parse_server_text(await ws.recv()), protocol.Goal
                ):
                    pass
                return goal

        asyncio.run(connect_and_drop())

        def field_state():
            robots = client.get(f"/api/missions/{mid}").json()["robots"]
            return next(r for r in robots if r["name"] == "field")

        lost = wait_for(lambda: field_state()["state"] == "lost" and field_state(), what="lost")
        assert lost["goal"] is None
        assert client.get(f"/api/missions/{mid}").json()["status"] == "running"

        # The simulated teammate is a process that takes a few seconds to start.
        def sim_started() -> bool:
            robots = client.get(f"/api/missions/{mid}").json()["robots"]
            return next(r for r in robots if r["name"] == "sim1")["panoramas"] >= 1

        wait_for(sim_started, what="the simulated robot's first panorama")
        driver = SimulatedDriver(load_world("office"), 128)
        robot = RobotClient(url, token, driver, name="field")
        reason = asyncio.run(asyncio.wait_for(robot.run(), 90))
        assert reason == "panorama budget reached"
        mission = wait_status(client, mid, {"completed"})
        field = next(r for r in mission["robots"] if r["name"] == "field")
        sim = next(r for r in mission["robots"] if r["name"] == "sim1")
        assert field["panoramas"] == len(robot.acked) >= 1 and sim["panoramas"] >= 1


def test_bad_tokens_and_versions_are_refused(server):
    url = f"{server.ws_url}/api/robots/connect"

    async def attempt(message: str) -> int:
        async with websockets.connect(url) as ws:
            await ws.send(message)
            try:
                while True:
                    await asyncio.wait_for(ws.recv(), 10)
            except websockets.ConnectionClosed as exc:
                return exc.rcvd.code

    bad_token = protocol.Hello(protocol=1, token="not-a-real-token")
    assert asyncio.run(attempt(protocol.encode_text(bad_token))) == protocol.CLOSE_BAD_TOKEN
    future = protocol.Hello(protocol=99, token="whatever-token")
    assert asyncio.run(attempt(protocol.encode_text(future))) == protocol.CLOSE_BAD_VERSION
    assert asyncio.run(attempt("{not json")) == protocol.CLOSE_PROTOCOL_ERROR


def test_sim_robots_as_separate_processes(start_server):
    server = start_server({"VANTAGE_SIM_ROBOT_PROCESSES": "1"})
    body = lab_mission("procs", "p1", "p2", planner="frontier")
    with httpx.Client(base_url=server.url, timeout=30) as client:
        mid = client.post("/api/missions", json=body).json()["id"]
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        assert wait_status(client, mid, {"completed"})["panorama_count"] == 3


def test_graceful_shutdown_tells_robots_to_reconnect(start_server, tmp_path):
    data = tmp_path / "graceful"
    server = start_server(SLOW, data_dir=data)
    body = {
        "name": "g",
        "world": "lab",
        "planner": "frontier",
        "panorama_width": 128,
        "robots": [{"name": "sim1"}, {"name": "field", "kind": "remote"}],
    }
    with httpx.Client(base_url=server.url, timeout=30) as client:
        created = client.post("/api/missions", json=body).json()
        mid = created["id"]
        token = next(r["token"] for r in created["robots"] if r["name"] == "field")
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        wait_for(
            lambda: client.get(f"/api/missions/{mid}").json()["panorama_count"] >= 2,
            what="two panoramas",
        )

        async def connect_then_stop_server() -> int:
            async with websockets.connect(f"{server.ws_url}/api/robots/connect") as ws:
                hello = protocol.Hello(protocol=protocol.PROTOCOL_VERSION, token=token)
                await ws.send(protocol.encode_text(hello))
                await ws.recv()  # welcome
                await asyncio.to_thread(server.stop)  # SIGINT: uvicorn's graceful shutdown
                try:
                    while True:
                        await asyncio.wait_for(ws.recv(), 20)
                except websockets.ConnectionClosed as exc:
                    return exc.rcvd.code if exc.rcvd else 1006

        assert asyncio.run(connect_then_stop_server()) == protocol.CLOSE_RECONNECT
        assert server.proc.returncode is not None
    again = start_server(data_dir=data)
    with httpx.Client(base_url=again.url, timeout=30) as client:
        mission = client.get(f"/api/missions/{mid}").json()
        assert mission["status"] == "paused"
        stored = len(client.get(f"/api/missions/{mid}/panoramas").json())
        assert stored == mission["panorama_count"] >= 2


def test_oversized_and_silent_robots_are_disconnected(start_server):
    server = start_server(
        {"VANTAGE_MAX_WS_MESSAGE_BYTES": "200000", "VANTAGE_HEARTBEAT_SECONDS": "0.5"}
    )
    body = {
        "name": "limits",
        "world": "lab",
        "planner": "frontier",
        "panorama_width": 128,
        "robots": [{"name": "field", "kind": "remote"}],
    }
    with httpx.Client(base_url=server.url, timeout=30) as client:
        created = client.post("/api/missions", json=body).json()
        mid, token = created["id"], created["robots"][0]["token"]

        async def session(payload: bytes | None) -> int:
            async with websockets.connect(f"{server.ws_url}/api/robots/connect") as ws:
                hello = protocol.Hello(protocol=protocol.PROTOCOL_VERSION, token=token)
                await ws.send(protocol.encode_text(hello))
                await ws.recv()  # welcome
                if payload is not None:
                    await ws.send(payload)
                try:
                    while True:
                        await asyncio.wait_for(ws.recv(), 10)
                except websockets.ConnectionClosed as exc:
                    return exc.rcvd.code if exc.rcvd else 1006

        assert asyncio.run(session(b"\0" * 300_000)) == protocol.CLOSE_TOO_BIG
        # No heartbeat for three periods: the server hangs up and marks the robot lost.
        assert asyncio.run(session(None)) == protocol.CLOSE_PROTOCOL_ERROR
        robot = client.get(f"/api/missions/{mid}").json()["robots"][0]
        assert robot["state"] == "lost"


def test_restart_reason_is_shown_with_the_paused_mission(start_server, tmp_path):
    data = tmp_path / "reason"
    server = start_server(SLOW, data_dir=data)
    with httpx.Client(base_url=server.url, timeout=30) as client:
        body = lab_mission("reason", max_panoramas=50)
        mid = client.post("/api/missions", json=body).json()["id"]
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        running = client.get(f"/api/missions/{mid}").json()
        assert running["status"] == "running" and running["status_reason"] is None
    server.kill()

    again = start_server(data_dir=data)
    with httpx.Client(base_url=again.url, timeout=30) as client:
        mission = client.get(f"/api/missions/{mid}").json()
        assert mission["status"] == "paused"
        assert mission["status_reason"] == "server restarted"
        assert mission["termination"] is None  # paused, not over
        listed = next(m for m in client.get("/api/missions").json() if m["id"] == mid)
        assert listed["status_reason"] == "server restarted"
        assert client.post(f"/api/missions/{mid}/resume").json()["status"] == "running"
        assert client.get(f"/api/missions/{mid}").json()["status_reason"] is None
        client.post(f"/api/missions/{mid}/stop").raise_for_status()
        stopped = wait_status(client, mid, {"stopped"})
        assert stopped["status_reason"] == stopped["termination"] == "operator stop"


def test_after_a_restart_no_robot_of_a_mission_that_was_not_running_reads_connected(
    start_server, tmp_path
):
    """A remote robot connected to a created mission reads idle; once the server is killed
    and started again nothing is connected, so it reads offline, not idle."""
    data = tmp_path / "idle"
    server = start_server(data_dir=data)
    body = {
        "name": "idle",
        "world": "lab",
        "planner": "frontier",
        "robots": [{"name": "field", "kind": "remote"}],
    }
    with httpx.Client(base_url=server.url, timeout=30) as client:
        created = client.post("/api/missions", json=body).json()
        mid, token = created["id"], created["robots"][0]["token"]

        async def connect():
            ws = await websockets.connect(f"{server.ws_url}/api/robots/connect")
            hello = protocol.Hello(protocol=protocol.PROTOCOL_VERSION, token=token)
            await ws.send(protocol.encode_text(hello))
            assert isinstance(protocol.parse_server_text(await ws.recv()), protocol.Welcome)
            return ws

        loop = asyncio.new_event_loop()
        ws = loop.run_until_complete(connect())
        state = lambda: client.get(f"/api/missions/{mid}").json()["robots"][0]["state"]  # noqa: E731
        wait_for(lambda: state() == "idle", what="the connected robot reading idle")
        server.kill()
        loop.run_until_complete(ws.close())
        loop.close()

    again = start_server(data_dir=data)
    with httpx.Client(base_url=again.url, timeout=30) as client:
        mission = client.get(f"/api/missions/{mid}").json()
        assert mission["status"] == "created"
        assert [r["state"] for r in mission["robots"]] == ["offline"]
