"""A real `vantage serve` in a subprocess on a free port, and helpers to drive it."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    """`python -m server.cli serve`; start() waits for /api/health, kill() is kill -9."""

    def __init__(self, data_dir: Path, env: dict | None = None, database_url: str | None = None):
        self.data_dir = data_dir
        self.port = free_port()
        self.env = {**os.environ, "VANTAGE_SIM_TIME_SCALE": "0", **(env or {})}
        self.env.pop("VANTAGE_DATABASE_URL", None)
        if database_url is not None:
            self.env["VANTAGE_DATABASE_URL"] = database_url
        self.database_url = database_url or f"sqlite:///{data_dir / 'vantage.sqlite3'}"
        """Where this server's rows are: its SQLite file, or a PostgreSQL database."""
        self.proc: subprocess.Popen | None = None
        self.log = data_dir / "server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self) -> ServerProcess:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "server.cli",
            "serve",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
        ]
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(
                cmd, cwd=REPO, env=self.env, stdout=log, stderr=subprocess.STDOUT
            )
        # 60 s: a start imports the engine, and the shared CI machine can be very busy.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.log.read_text()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                time.sleep(0.1)
        self.kill()  # not left running (and warned about) once the test has failed
        raise RuntimeError(f"server did not come up in 60 s: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.kill()


def lab_mission(name: str, *robots: str, planner="angle", panorama_width=128, max_panoramas=3):
    """A POST /api/missions body: simulated robots (default "a" and "b") on the lab world."""
    return {
        "name": name,
        "world": "lab",
        "planner": planner,
        "robots": [{"name": r, "kind": "sim"} for r in robots or ("a", "b")],
        "panorama_width": panorama_width,
        "max_panoramas": max_panoramas,
    }


def wait_status(client: httpx.Client, mission_id: int, statuses, timeout_s=90.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        mission = client.get(f"/api/missions/{mission_id}").json()
        if mission["status"] in statuses:
            return mission
        time.sleep(0.2)
    raise AssertionError(f"mission {mission_id} still {mission['status']}, wanted {statuses}")
