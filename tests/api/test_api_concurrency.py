"""Work that happens at once does not fail or stall: identical missions side by side (their
panoramas are the same blobs, written at the same moment), and a large map upload while the
server keeps answering /api/health.

Run as a script, it measures the health latency during uploads of the large map on a fresh
server (the figure in docs/server.md):

    .venv/bin/python tests/api/test_api_concurrency.py [--uploads 3]
"""

from __future__ import annotations

import argparse
import io
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from live_server import ServerProcess, lab_mission, wait_status
from PIL import Image

LARGE_MAP_YAML = "image: large.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
HEALTH_P95_BOUND_MS = 250.0
"""Generous for a loaded 2-core test machine; the issue's target is 50 ms (docs/server.md)."""


def test_identical_missions_side_by_side_both_complete(client):
    body = lab_mission("twin", "a", max_panoramas=3)
    ids = [client.post("/api/missions", json=body).json()["id"] for _ in range(2)]
    for mid in ids:
        client.post(f"/api/missions/{mid}/start").raise_for_status()
    for mid in ids:
        done = wait_status(client, mid, {"completed", "failed"})
        assert done["status"] == "completed", done["termination"]
        assert done["panorama_count"] == 3
    first, second = (client.get(f"/api/missions/{mid}/panoramas").json() for mid in ids)
    for a, b in zip(first, second, strict=True):
        assert client.get(a["color_url"]).content == client.get(b["color_url"]).content


def large_map(rows: int = 4000, cols: int = 6000) -> bytes:
    """A legal rows x cols binary PGM (24 M cells at the default): rooms of 20 x 30 m."""
    grey = np.full((rows, cols), 254, dtype=np.uint8)
    grey[:20], grey[-20:], grey[:, :20], grey[:, -20:] = 0, 0, 0, 0
    grey[::400], grey[:, ::600] = 0, 0
    grey[200::400], grey[:, 300::600] = 254, 254  # doorways
    buf = io.BytesIO()
    Image.fromarray(grey).save(buf, format="PPM")  # greyscale: binary PGM (P5)
    return buf.getvalue()


def health_during_upload(url: str, name: str, image: bytes) -> tuple[int, list[float]]:
    """(the upload's status, /api/health latencies in ms polled while it ran)."""
    status = {}

    def upload() -> None:
        files = {"yaml": ("large.yaml", LARGE_MAP_YAML), "image": ("large.pgm", image)}
        with httpx.Client(base_url=url, timeout=300) as c:
            status["code"] = c.post("/api/maps", data={"name": name}, files=files).status_code

    thread = threading.Thread(target=upload)
    latencies = []
    with httpx.Client(base_url=url, timeout=30) as c:
        c.get("/api/health")  # the connection is open before the upload starts
        thread.start()
        while thread.is_alive():
            start = time.perf_counter()
            c.get("/api/health").raise_for_status()
            latencies.append((time.perf_counter() - start) * 1000)
            time.sleep(0.02)
    thread.join()
    return status["code"], latencies


def test_large_map_upload_does_not_stall_the_server(client, server):
    code, latencies = health_during_upload(server.url, "large", large_map())
    assert code == 201
    assert len(latencies) >= 20, "the upload was too quick to measure anything"
    p95 = float(np.percentile(latencies, 95))
    assert p95 <= HEALTH_P95_BOUND_MS, f"health p95 {p95:.0f} ms during the upload"
    large = next(w for w in client.get("/api/worlds").json() if w["name"] == "large")
    assert (large["rows"], large["cols"]) == (4000, 6000)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--uploads", type=int, default=3)
    args = parser.parse_args()
    image = large_map()
    with tempfile.TemporaryDirectory() as tmp:
        server = ServerProcess(Path(tmp)).start()
        try:
            for k in range(args.uploads):
                start = time.perf_counter()
                code, ms = health_during_upload(server.url, f"large{k}", image)
                seconds = time.perf_counter() - start
                p50, p95 = np.percentile(ms, [50, 95])
                print(
                    f"upload {k}: {code} in {seconds:.1f} s; health p50 {p50:.0f} ms, "
                    f"p95 {p95:.0f} ms, max {max(ms):.0f} ms over {len(ms)} requests"
                )
        finally:
            server.stop()


if __name__ == "__main__":
    main()
