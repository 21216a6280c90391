"""The server's memory comes back: map uploads leave its resident set where it was (the
world cache off, so nothing is kept by design; docs/server.md, Hardening). On SQLite only:
what is measured is the server process's allocator, which is the same on either database."""

from __future__ import annotations

import time

import httpx
import pytest

from server.bench.memory import map_pgm, rss_mb, upload_map

GROWTH_BOUND_MB = 50
"""Before `vantage serve` fixed glibc's mmap threshold, each 4 M-cell upload kept ~50 MB."""


@pytest.mark.parametrize("backend", ["sqlite"])
def test_map_uploads_give_their_memory_back(start_server):
    server = start_server({"VANTAGE_WORLD_CACHE_BYTES": "0", "VANTAGE_ENABLE_VISER": "0"})
    with httpx.Client(base_url=server.url, timeout=120) as client:
        upload_map(client, "warm-up", map_pgm(2000, 2000, 0))
        time.sleep(1)
        start = rss_mb(server.proc.pid)
        for k in range(4):
            upload_map(client, f"map{k}", map_pgm(2000, 2000, k + 1))
        time.sleep(1)
        growth = rss_mb(server.proc.pid) - start
    assert growth < GROWTH_BOUND_MB, f"resident set grew {growth:.0f} MB over 4 uploads"
