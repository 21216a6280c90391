"""Server benchmark: does the server's memory come back after missions and map uploads?

    python -m server.bench.memory [--missions 10] [--uploads 10] [--rows 2000 --cols 2000]

Starts `vantage serve` in a subprocess; one warm-up mission and one warm-up upload load
the engine, compile its kernels and fill the allocator's pools; the server's resident set
(VmRSS of /proc) is then the start. Runs the missions (lab, two simulated robots, run to
completion, their archives downloaded) and the uploads (each a new map name, its world
built by a mission's creation), and prints one JSON line with the resident set at the
start, its peak and at the end (after a few seconds' rest). Uploaded worlds stay in the
world cache up to VANTAGE_WORLD_CACHE_BYTES by design: the line gives the cache's bound.
"""

from __future__ import annotations

import argparse
import io
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from server.bench.harness import ServeProcess, optional

MAP_YAML = (
    "image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def rss_mb(pid: int) -> float:
    """The process's resident set, MB, from /proc (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for pid {pid}")


def map_pgm(rows: int, cols: int, seed: int) -> bytes:
    """A walled room with a few random pillars, as a binary PGM."""
    rng = np.random.default_rng(seed)
    grey = np.full((rows, cols), 254, np.uint8)
    grey[:4], grey[-4:], grey[:, :4], grey[:, -4:] = 0, 0, 0, 0
    for r, c in rng.integers(20, (rows - 40, cols - 40), size=(20, 2)):
        grey[r : r + 10, c : c + 10] = 0
    header = f"P5\n{cols} {rows}\n255\n".encode()
    return header + grey.tobytes()


def _mission(client, name: str, world: str, start=None) -> int:
    robots = [{"name": "a", "kind": "sim"}, {"name": "b", "kind": "sim"}]
    if start is not None:
        robots = [{"name": "a", "kind": "sim", "start": start}]
    body = {
        "name": name,
        "world": world,
        "planner": "angle",
        "robots": robots,
        "panorama_width": 128,
        "max_panoramas": 3,
    }
    created = client.post("/api/missions", json=body)
    created.raise_for_status()
    return created.json()["id"]


def _run_mission(client, name: str) -> None:
    mid = _mission(client, name, "lab")
    client.post(f"/api/missions/{mid}/start").raise_for_status()
    deadline = time.monotonic() + 120
    while client.get(f"/api/missions/{mid}").json()["status"] != "completed":
        if time.monotonic() > deadline:
            raise SystemExit(f"mission {name} did not complete within 120 s")
        time.sleep(0.2)
    with client.stream("GET", f"/api/missions/{mid}/archive") as archive:
        for _ in archive.iter_bytes():
            pass


def upload_map(client, name: str, image: bytes) -> None:
    files = {
        "yaml": ("m.yaml", MAP_YAML.encode(), "application/x-yaml"),
        "image": ("m.pgm", io.BytesIO(image), "image/x-portable-graymap"),
    }
    client.post("/api/maps", data={"name": name}, files=files).raise_for_status()
    # A mission on it builds and caches the uploaded world (the upload alone only reads it).
    _mission(client, f"on {name}", name, start=[1.0, 1.0])


def _sample(pid: int, peak: list[float]) -> float:
    now = rss_mb(pid)
    peak[0] = max(peak[0], now)
    return now


def measure(args) -> dict:
    httpx = optional("httpx")
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            "VANTAGE_SIM_TIME_SCALE": "0",
            "VANTAGE_ENABLE_VISER": "0",
            "VANTAGE_WORLD_CACHE_BYTES": str(args.world_cache_bytes),
        }
        server = ServeProcess(Path(tmp), env).start(timeout_s=60)
        pid = server.proc.pid
        try:
            with httpx.Client(base_url=server.url, timeout=120) as client:
                _run_mission(client, "warm-up")
                upload_map(client, "warm-up", map_pgm(args.rows, args.cols, 0))
                time.sleep(args.rest)
                start = rss_mb(pid)
                peak = [start]
                for k in range(max(args.missions, args.uploads)):
                    if k < args.missions:
                        _run_mission(client, f"m{k}")
                        _sample(pid, peak)
                    if k < args.uploads:
                        image = map_pgm(args.rows, args.cols, k + 1)
                        upload_map(client, f"u{k}", image)
                        _sample(pid, peak)
                time.sleep(args.rest)
                end = rss_mb(pid)
        finally:
            server.stop()
    return {
        "missions": args.missions,
        "uploads": args.uploads,
        "map_cells": args.rows * args.cols,
        "world_cache_bytes": args.world_cache_bytes,
        "rss_start_mb": round(start, 1),
        "rss_peak_mb": round(peak[0], 1),
        "rss_end_mb": round(end, 1),
        "rss_growth_mb": round(end - start, 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=10)
    parser.add_argument("--uploads", type=int, default=10)
    parser.add_argument("--rows", type=int, default=2000, help="uploaded map rows")
    parser.add_argument("--cols", type=int, default=2000, help="uploaded map columns")
    parser.add_argument("--rest", type=float, default=5.0, help="seconds before measuring")
    parser.add_argument(
        "--world-cache-bytes", type=int, default=512 * 1024 * 1024, help="the server's cache"
    )
    args = parser.parse_args(argv)
    print(json.dumps(measure(args)))


if __name__ == "__main__":
    main()
