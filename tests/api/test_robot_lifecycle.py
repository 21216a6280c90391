"""A robot's life beside its server: simulated robot processes die with the server (even
on kill -9), a refused robot gets one line, not a traceback, and keys stay out of the logs."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import httpx
from live_server import REPO, lab_mission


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
    server.stop()
    log = server.log.read_text()
    assert "/api/missions?access_token=***" in log
    assert key not in log
