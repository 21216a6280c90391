"""A robot's life beside its server: simulated robot processes die with the server (even
on kill -9) and are restarted (a bounded number of times) when lost, API tokens stay valid,
a refused or abandoned robot gets one line, not a traceback, and keys stay out of the logs."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
import websockets
import websockets.sync.client
from live_server import REPO, free_port, lab_mission

from server.robots import protocol


def _robot_processes(port: int) -> list[int]:
    """Pids of `vantage robot` processes started for the server on this port."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"robot" in cmdline and f"ws://127.0.0.1:{port}/api/robots/connect".encode() in cmdline:
            pids.append(int(proc.name))
    return pids


def test_simulated_robot_processes_die_with_a_killed_server(start_server):
    server = start_server({"VANTAGE_SIM_ROBOT_PROCESSES": "1", "VANTAGE_SIM_TIME_SCALE": "1"})
    body = {**lab_mission("orphans", "p1", "p2"), "world": "office", "max_panoramas": 100}
    with httpx.Client(base_url=server.url, timeout=30) as client:
        mid = client.post("/api/missions", json=body).json()["id"]
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        deadline = time.monotonic() + 60
        while len(_robot_processes(server.port)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(_robot_processes(server.port)) == 2
    server.kill()
    deadline = time.monotonic() + 30
    while _robot_processes(server.port) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _robot_processes(server.port) == [], "robot processes outlived their server"


def test_a_refused_robot_gets_one_line_and_exit_status_2(server):
    url = f"{server.ws_url}/api/robots/connect"
    cmd = [sys.executable, "-m", "server.cli", "robot", "--sim", "--server", url]
    cmd += ["--world", "lab", "--token", "not-a-token", "--panorama-width", "64"]
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == "vantage: error: server refused the robot: unknown robot token"


def test_the_api_key_is_not_written_to_the_access_log(start_server, tmp_path):
    key = "s3cret-key-for-the-log-test"
    server = start_server({"VANTAGE_API_KEY": key})
    with httpx.Client(base_url=server.url, timeout=30) as client:
        assert client.get(f"/api/missions?access_token={key}").status_code == 200
        client.post("/api/missions", json={}, headers={"Authorization": f"Bearer {key}"})

    async def socket_with_the_key():
        url = f"{server.ws_url}/api/robots/connect?access_token={key}"
        async with websockets.connect(url):
            pass

    asyncio.run(socket_with_the_key())
    server.stop()
    log = server.log.read_text()
    assert "/api/missions?access_token=***" in log
    assert '"WebSocket /api/robots/connect?access_token=***"' in log
    assert key not in log


def test_a_robot_without_the_servers_key_gives_up_with_one_line(start_server):
    """4401 is final: retrying cannot bring the key (it retried silently forever)."""
    server = start_server({"VANTAGE_API_KEY": "the-servers-key-4401"})
    url = f"{server.ws_url}/api/robots/connect"
    cmd = [sys.executable, "-m", "server.cli", "robot", "--sim", "--server", url]
    cmd += ["--world", "lab", "--token", "not-a-token", "--panorama-width", "64"]
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "vantage: error: server refused the robot: missing or wrong API key; give the "
        "server's key with --api-key or VANTAGE_ROBOT_API_KEY"
    )


def test_a_robot_gives_up_on_an_unreachable_server_with_one_line():
    url = f"ws://127.0.0.1:{free_port()}/api/robots/connect"
    cmd = [sys.executable, "-m", "server.cli", "robot", "--sim", "--server", url]
    cmd += ["--world", "lab", "--token", "any-token", "--give-up-after", "1.5"]
    started = time.monotonic()
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    line = done.stderr.strip()
    assert re.fullmatch(
        rf"vantage: error: gave up: no connection to {re.escape(url)} for (\d+) s "
        r"\(--give-up-after\)",
        line,
    ), line
    assert int(line.split(" for ")[1].split()[0]) >= 2  # 1.5 s, rounded
    assert time.monotonic() - started < 30


def _seed_of(pid: int) -> int:
    argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    return int(argv[argv.index(b"--seed") + 1])


async def _events(server, mission_id: int) -> list[dict]:
    """The mission's stored events, as an operator's stream replays them."""
    url = f"{server.ws_url}/api/missions/{mission_id}/events"
    events = []
    async with websockets.connect(url) as ws:
        try:
            while True:
                events.append(json.loads(await asyncio.wait_for(ws.recv(), 1.5)))
        except TimeoutError:
            return events


def _robot_events(server, mission_id: int, kind: str, robot: str) -> list[dict]:
    events = asyncio.run(_events(server, mission_id))
    return [e["data"] for e in events if e["type"] == kind and e["data"]["robot"] == robot]


def _connected(client, mission_id: int) -> set[str]:
    robots = client.get(f"/api/missions/{mission_id}").json()["robots"]
    return {r["name"] for r in robots if r["state"] not in ("offline", "lost")}


def _wait(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.3)
    raise AssertionError(f"not within {timeout_s} s: {what}")


@pytest.mark.parametrize("backend", ["sqlite"])  # the supervisor's, on either database
def test_api_tokens_rejoin_and_lost_simulated_robots_are_restarted_a_bounded_number_of_times(
    start_server,
):
    server = start_server({"VANTAGE_SIM_ROBOT_PROCESSES": "1", "VANTAGE_SIM_TIME_SCALE": "1"})
    body = {**lab_mission("lifecycle", "p1", "p2"), "world": "office", "max_panoramas": 100}
    with httpx.Client(base_url=server.url, timeout=30) as client:
        created = client.post("/api/missions", json=body).json()
        mid = created["id"]
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        _wait(lambda: _connected(client, mid) == {"p1", "p2"}, 60, "both robots connected")

        # The token the API returned still admits p1, though the server started p1 itself.
        token = next(r["token"] for r in created["robots"] if r["name"] == "p1")
        with websockets.sync.client.connect(f"{server.ws_url}/api/robots/connect") as ws:
            ws.send(protocol.encode_text(protocol.Hello(protocol=1, token=token)))
            welcome = protocol.parse_server_text(ws.recv(timeout=30))
            assert isinstance(welcome, protocol.Welcome) and welcome.robot == "p1"
            # The replaced simulated p1 ends instead of fighting for its robot.
            _wait(lambda: len(_robot_processes(server.port)) == 1, 30, "p1's process ends")
            assert client.get(f"/api/missions/{mid}").json()["status"] == "running"
        # The hand-connected p1 left: the server starts its simulated p1 again.
        restarted = _wait(
            lambda: _robot_events(server, mid, "robot_restarted", "p1"), 30, "p1 restarted"
        )
        assert restarted[0]["restart"] == 1 and restarted[0]["of"] == 3
        _wait(lambda: len(_robot_processes(server.port)) == 2, 60, "p1 runs again")

        # p2's process killed again and again: three restarts, then the limit, said once.
        for kill in range(4):
            pids = [
                p
                for p in _robot_processes(server.port)
                if _seed_of(p) == max(_seed_of(q) for q in _robot_processes(server.port))
            ]
            os.kill(pids[0], signal.SIGKILL)
            if kill < 3:
                _wait(
                    lambda k=kill: (
                        len(_robot_events(server, mid, "robot_restarted", "p2")) > k
                        and len(_robot_processes(server.port)) == 2
                    ),
                    60,
                    f"p2 restart {kill + 1}",
                )
        limit = _wait(
            lambda: _robot_events(server, mid, "robot_restart_limit", "p2"), 30, "the limit"
        )
        assert limit[0]["restarts"] == 3
        time.sleep(2 * 1.0 + 1)
        assert [e["restart"] for e in _robot_events(server, mid, "robot_restarted", "p2")] == [
            1,
            2,
            3,
        ]
        assert len(_robot_processes(server.port)) == 1
        mission = client.get(f"/api/missions/{mid}").json()
        assert mission["status"] == "running"
        assert {r["name"]: r["state"] for r in mission["robots"]}["p2"] == "lost"
        client.post(f"/api/missions/{mid}/stop").raise_for_status()
