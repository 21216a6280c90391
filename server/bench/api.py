"""Server benchmark: API latency and protocol bytes while a team of robots explores.

    python -m server.bench.api [--robots 4] [--streams 10] [--seconds 30] [--world office]

Starts `vantage serve` in a subprocess, runs a mission of simulated robots plus one
remote robot (this process, via the robot client, to count protocol bytes), keeps operator
event streams open, and times API requests while the planners run. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import websockets

from server.bench.harness import ServeProcess, optional
from server.robots.client import RobotClient, SimulatedDriver
from server.worlds.world import load_world


async def _stream(url: str, counts: list[int], k: int) -> None:
    async with websockets.connect(url) as ws:
        async for _ in ws:
            counts[k] += 1


def _mission_body(args) -> dict:
    robots = [{"name": f"sim{i}", "kind": "sim"} for i in range(args.robots)]
    robots.append({"name": "probe", "kind": "remote"})
    return {
        "name": "bench",
        "world": args.world,
        "planner": "angle",
        "robots": robots,
        "panorama_width": args.width,
        "max_panoramas": args.max_panoramas,
    }


async def _time_requests(client, mid: int, seconds: float) -> list[float]:
    """GET mission, health and panorama list in a loop while the mission runs; seconds each."""
    latencies, t_end = [], time.monotonic() + seconds
    status = "running"
    while time.monotonic() < t_end and status == "running":
        for path in (f"/api/missions/{mid}", "/api/health", f"/api/missions/{mid}/panoramas"):
            t0 = time.perf_counter()
            r = await client.get(path)
            latencies.append(time.perf_counter() - t0)
            if path.endswith(str(mid)):
                status = r.json()["status"]
        await asyncio.sleep(0.05)
    return latencies


async def _bench(base: str, ws_base: str, args) -> dict:
    httpx = optional("httpx")
    async with httpx.AsyncClient(base_url=base, timeout=30) as client:
        created = (await client.post("/api/missions", json=_mission_body(args))).json()
        mid = created["id"]
        token = created["robots"][-1]["token"]
        counts = [0] * args.streams
        streams = [
            asyncio.create_task(_stream(f"{ws_base}/api/missions/{mid}/events", counts, k))
            for k in range(args.streams)
        ]
        driver = SimulatedDriver(load_world(args.world), args.width, time_scale=args.time_scale)
        probe = RobotClient(f"{ws_base}/api/robots/connect", token, driver, name="probe")
        probe_task = asyncio.create_task(probe.run())
        (await client.post(f"/api/missions/{mid}/start")).raise_for_status()
        latencies = await _time_requests(client, mid, args.seconds)
        mission = (await client.get(f"/api/missions/{mid}")).json()
        await client.post(f"/api/missions/{mid}/stop")
        await asyncio.wait_for(probe_task, 30)
        for task in streams:
            task.cancel()
    ms = np.array(latencies) * 1000
    acked = max(1, len(probe.acked))
    return {
        "robots": args.robots + 1,
        "streams": args.streams,
        "width": args.width,
        "requests": len(ms),
        "p50_ms": round(float(np.percentile(ms, 50)), 1),
        "p95_ms": round(float(np.percentile(ms, 95)), 1),
        "max_ms": round(float(ms.max()), 1),
        "panoramas": mission["panorama_count"],
        "status_at_end": mission["status"],
        "probe_panoramas": len(probe.acked),
        "probe_sent_bytes_per_panorama": round(probe.control_bytes_sent / acked),
        "probe_received_bytes_per_panorama": round(probe.control_bytes_received / acked),
        "events_per_stream": int(np.mean(counts)),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=4, help="server-run sim robots (+1 probe)")
    parser.add_argument("--streams", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=30)
    parser.add_argument("--world", default="office")
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--max-panoramas", type=int, default=60)
    parser.add_argument("--time-scale", type=float, default=0.1)
    args = parser.parse_args(argv)
    optional("httpx")
    with tempfile.TemporaryDirectory() as tmp:
        env = {"VANTAGE_SIM_TIME_SCALE": str(args.time_scale)}
        server = ServeProcess(Path(tmp), env).start(timeout_s=30)
        try:
            result = asyncio.run(_bench(server.url, server.ws_url, args))
        finally:
            server.stop()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
