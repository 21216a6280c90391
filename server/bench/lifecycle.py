"""Server benchmark: kill -9 the server again and again during a team's mission.

    python -m server.bench.lifecycle [--kills 5] [--robots 4] [--world office]

A mission of simulated robots (processes, as by default) plus one remote robot run from
this process through the robot client, which keeps the indices the server acknowledged.
Each round: start `vantage serve` on the same port and data folder, resume the mission,
wait for new panoramas, list them, kill -9 the server, and time how long its robot
processes outlive it. The next start must still hold every panorama listed or
acknowledged before the kill. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import tempfile
import threading
import time
from pathlib import Path

from server.api.inprocess import free_port
from server.bench.harness import ServeProcess, optional
from server.robots.client import RobotClient, SimulatedDriver
from server.worlds.world import load_world


def robot_processes(port: int) -> list[int]:
    """Pids of `vantage robot` processes started for the server on this port."""
    url = f"ws://127.0.0.1:{port}/api/robots/connect".encode()
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                argv = (proc / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"robot" in argv and url in argv:
                pids.append(int(proc.name))
    return pids


def _probe(url: str, token: str, world, width: int) -> tuple[RobotClient, threading.Thread]:
    """The remote robot, in a thread of its own; it reconnects after every restart."""
    driver = SimulatedDriver(world, width, time_scale=0.2)
    client = RobotClient(url, token, driver, name="probe", give_up_after_s=600)
    thread = threading.Thread(target=lambda: asyncio.run(client.run()), daemon=True)
    thread.start()
    return client, thread


def _wait(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return False


def measure(args) -> dict:
    httpx = optional("httpx")
    port = free_port()
    env = {"VANTAGE_SIM_TIME_SCALE": str(args.time_scale), "VANTAGE_ENABLE_VISER": "0"}
    rounds, lost, probe = [], [], None
    mid, listed, acked = 0, set(), []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        for k in range(args.kills):
            server = ServeProcess(data, env, port=port).start(timeout_s=60)
            client = httpx.Client(base_url=server.url, timeout=30)
            if k == 0:
                robots = [{"name": f"sim{i}", "kind": "sim"} for i in range(args.robots)]
                body = {
                    "name": "kill -9",
                    "world": args.world,
                    "planner": "angle",
                    "robots": [*robots, {"name": "probe", "kind": "remote"}],
                    "panorama_width": args.width,
                    "max_panoramas": 10_000,
                }
                created = client.post("/api/missions", json=body).json()
                mid, token = created["id"], created["robots"][-1]["token"]
                client.post(f"/api/missions/{mid}/start").raise_for_status()
                url = f"{server.ws_url}/api/robots/connect"
                probe, _ = _probe(url, token, load_world(args.world), args.width)
            else:
                stored = client.get(f"/api/missions/{mid}/panoramas").json()
                ids = {p["id"] for p in stored}
                probe_indices = {p["index"] for p in stored if p["robot"] == "probe"}
                lost.append(len(listed - ids) + len(set(acked) - probe_indices))
                client.post(f"/api/missions/{mid}/resume").raise_for_status()
            count = client.get(f"/api/missions/{mid}").json()["panorama_count"]
            _wait(
                lambda c=client, m=mid, n=count: (
                    c.get(f"/api/missions/{m}").json()["panorama_count"]
                    >= n + args.panoramas_per_round
                ),
                120,
            )
            listed = {p["id"] for p in client.get(f"/api/missions/{mid}/panoramas").json()}
            acked = list(probe.acked)
            alive_before = len(robot_processes(port))
            client.close()
            server.proc.send_signal(signal.SIGKILL)
            server.proc.wait(10)
            server.log.close()
            killed = time.monotonic()
            gone = _wait(lambda: not robot_processes(port), 60)
            rounds.append(
                {
                    "panoramas": len(listed),
                    "probe_acked": len(acked),
                    "robot_processes": alive_before,
                    "orphans_gone_s": round(time.monotonic() - killed, 1) if gone else None,
                }
            )
        server = ServeProcess(data, env, port=port).start(timeout_s=60)
        with httpx.Client(base_url=server.url, timeout=30) as client:
            stored = client.get(f"/api/missions/{mid}/panoramas").json()
            ids = {p["id"] for p in stored}
            probe_indices = {p["index"] for p in stored if p["robot"] == "probe"}
            lost.append(len(listed - ids) + len(set(acked) - probe_indices))
            client.post(f"/api/missions/{mid}/stop")
        server.stop()
    gone = [r["orphans_gone_s"] for r in rounds]
    return {
        "kills": args.kills,
        "robots": args.robots + 1,
        "panoramas_at_last_kill": rounds[-1]["panoramas"],
        "acknowledged_lost": sum(lost),
        "orphans_after_30_s": sum(1 for g in gone if g is None or g > 30),
        "orphans_gone_max_s": None if None in gone else max(gone),
        "rounds": rounds,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=5)
    parser.add_argument("--robots", type=int, default=4, help="server-run sim robots (+1 probe)")
    parser.add_argument("--world", default="office")
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--time-scale", type=float, default=0.2)
    parser.add_argument("--panoramas-per-round", type=int, default=3)
    args = parser.parse_args(argv)
    print(json.dumps(measure(args)))


if __name__ == "__main__":
    main()
