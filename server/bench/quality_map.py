"""The live image-quality map on a live mission: how soon it follows each panorama, and how
its share at the end compares with `vantage evaluate`'s ground truth.

    python -m server.bench.quality_map [--world office] [--robots 5] [--width 128] [--json]

Serves a temporary data directory in this process (uvicorn, no viser), runs one simulated
mission (angle planner, the world's default starts) and listens to its event stream. For
every panorama event it asks GET /api/missions/{id}/quality until the map holds that
panorama: the latency is from the event's arrival to that answer (grid replay and the
metric's kernel included). At the end, the live share of known wall under 20 px is put next
to the ground-truth share of the same captures (server/evaluation/report.py).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import tempfile
import time
from pathlib import Path

import httpx
import websockets

from server.api.inprocess import InProcessServer
from server.evaluation.report import evaluate_captures
from server.worlds.world import load_world


async def follow(server: InProcessServer, mission_id: int, timeout_s: float) -> list[float]:
    """Seconds from each panorama event to a quality map that holds it."""
    latencies = []
    url = f"ws://127.0.0.1:{server.port}/api/missions/{mission_id}/events"
    async with (
        websockets.connect(url, max_size=None) as ws,
        httpx.AsyncClient(base_url=server.url, timeout=60) as client,
    ):
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline:
            event = json.loads(await asyncio.wait_for(ws.recv(), timeout_s))
            if event.get("type") == "status" and event["data"]["status"] in (
                "completed", "stopped", "failed",
            ):  # fmt: skip
                return latencies
            if event.get("type") != "panorama":
                continue
            seen += 1
            t0 = time.monotonic()
            while True:
                q = (await client.get(f"/api/missions/{mission_id}/quality")).json()
                if q["panoramas"] >= seen:
                    break
                await asyncio.sleep(0.01)
            latencies.append(time.monotonic() - t0)
    return latencies


def run(world: str, robots: int, width: int, max_panoramas: int | None) -> dict:
    with tempfile.TemporaryDirectory() as data_dir:
        server = InProcessServer(Path(data_dir), enable_viser=False).start()
        try:
            with httpx.Client(base_url=server.url, timeout=60) as client:
                body = {
                    "name": "quality", "world": world, "planner": "angle",
                    "robots": [{"name": f"r{i}", "kind": "sim"} for i in range(robots)],
                    "panorama_width": width, "max_panoramas": max_panoramas,
                }  # fmt: skip
                mission_id = client.post("/api/missions", json=body).json()["id"]
                client.post(f"/api/missions/{mission_id}/start").raise_for_status()
                latencies = asyncio.run(follow(server, mission_id, 1800))
                live = client.get(f"/api/missions/{mission_id}/quality").json()
                panoramas = client.get(f"/api/missions/{mission_id}/panoramas").json()
        finally:
            server.stop()
    doc = {"world": world, "captures": [{"x": p["x"], "y": p["y"]} for p in panoramas]}
    truth = evaluate_captures(load_world(world), doc)
    a, b = live["share_seen_under_threshold"], truth["share_seen_under_threshold"]
    ordered = sorted(latencies)
    return {
        "world": world,
        "robots": robots,
        "panoramas": len(panoramas),
        "update_median_s": round(statistics.median(ordered), 3) if ordered else None,
        "update_p95_s": round(ordered[int(0.95 * (len(ordered) - 1))], 3) if ordered else None,
        "update_max_s": round(ordered[-1], 3) if ordered else None,
        "live_share_seen_under_20px": a,
        "truth_share_seen_under_20px": b,
        "difference_points": None if a is None or b is None else round(100 * (a - b), 2),
        "live_segments": live["wall_segments"],
        "truth_segments": truth["segments"],
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--world", default="office")
    parser.add_argument("--robots", type=int, default=5)
    parser.add_argument("--width", type=int, default=128, help="panorama width, px")
    parser.add_argument("--max-panoramas", type=int)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    report = run(args.world, args.robots, args.width, args.max_panoramas)
    print(json.dumps(report) if args.json else "\n".join(f"{k}: {v}" for k, v in report.items()))


if __name__ == "__main__":
    main()
