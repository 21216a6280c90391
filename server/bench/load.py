"""`vantage bench load`: many missions on one server: API latency, event delivery latency
and server memory while every mission's simulated team explores at once.

Starts a throwaway PostgreSQL cluster (server/bench/postgres.py; or uses --database), a
`vantage serve` on it, creates `missions` missions of `robots` simulated robots each,
opens one operator event stream per mission, starts them all and, until they finish,
times the operator's requests (mission list, a mission, its panoramas, health) from
`clients` concurrent pollers and samples the server's resident memory. An event's delivery
latency is the time from its row's creation (its `time`) to its arrival on the stream; the
server, the robots and this process share one clock.

The simulated robots stand in for robots that render and drive on their own hardware, so
the benchmark moves each robot process to the lowest CPU priority as soon as it appears
(`demote_robots`: SCHED_IDLE and nice 19, on Linux): on one machine they then take what
the server leaves, instead of a share of the cores beside it. They do the same work.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from server.bench.harness import ServeProcess, optional


@dataclass(frozen=True)
class LoadOptions:
    """What `vantage bench load` runs. Times in seconds."""

    missions: int = 10
    robots: int = 3
    """Simulated robots per mission (each a niced `vantage robot --sim` process)."""
    world: str = "office"
    planner: str = "angle"
    panorama_width: int = 256
    max_panoramas: int = 12
    """Budget per mission, so every mission ends and the run has a definite length."""
    clients: int = 4
    """Concurrent operator pollers."""
    time_scale: float = 0.05
    """VANTAGE_SIM_TIME_SCALE: robots drive for (path / speed) * scale real seconds."""
    timeout_s: float = 600.0
    database: str = "postgresql"
    """"postgresql" (a throwaway local cluster), "sqlite" (the embedded default) or a URL."""


def _rss_bytes(pid: int) -> int:
    """Resident memory of one process (VmRSS), 0 once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _event_time(event: dict) -> float | None:
    """An event's creation time (UTC seconds); SQLite returns it without a zone."""
    if "time" not in event or event.get("id") is None:
        return None
    moment = datetime.fromisoformat(event["time"])
    return (moment if moment.tzinfo else moment.replace(tzinfo=UTC)).timestamp()


async def _stream(url: str, after_s: list[float], latencies: list[float]) -> None:
    """Collect delivery latencies of the events created after after_s[0] (the start)."""
    websockets = optional("websockets")
    async with websockets.connect(url, max_size=None) as ws:
        async for message in ws:
            arrived = time.time()
            made = _event_time(json.loads(message))
            if made is not None and made >= after_s[0]:
                latencies.append(arrived - made)


async def _poll(client, mission_ids: list[int], latencies: list[float], done: asyncio.Event):
    k = 0
    while not done.is_set():
        mid = mission_ids[k % len(mission_ids)]
        k += 1
        for path in ("/api/missions", f"/api/missions/{mid}", f"/api/missions/{mid}/panoramas",
                     "/api/health"):  # fmt: skip
            t0 = time.perf_counter()
            (await client.get(path)).raise_for_status()
            latencies.append(time.perf_counter() - t0)
        await asyncio.sleep(0.05)


def demote_robots(pids: list[int], demoted: set[int]) -> None:
    """Give every thread of these processes the lowest CPU priority (SCHED_IDLE, nice 19),
    once per thread id; `demoted` holds the ones done. A no-op where Linux's SCHED_IDLE is
    missing."""
    if not hasattr(os, "SCHED_IDLE"):
        return
    for pid in pids:
        try:
            threads = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
        except OSError:
            continue
        for tid in threads:
            if tid in demoted:
                continue
            with contextlib.suppress(OSError):  # the thread or process is already gone
                os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
                os.setpriority(os.PRIO_PROCESS, tid, 19)
                demoted.add(tid)


async def _watch_robots(pid: int, peaks: dict, done: asyncio.Event) -> None:
    """Sample the server's and the robots' memory; demote each robot process as it starts."""
    demoted: set[int] = set()
    while not done.is_set():
        server = _rss_bytes(pid)
        children = _children(pid)
        demote_robots(children, demoted)
        robots = sum(_rss_bytes(c) for c in children)
        peaks["server"] = max(peaks["server"], server)
        peaks["robots"] = max(peaks["robots"], robots)
        await asyncio.sleep(0.1)


def _body(options: LoadOptions, k: int) -> dict:
    return {
        "name": f"load-{k}",
        "world": options.world,
        "planner": options.planner,
        "robots": [{"name": f"r{i}", "kind": "sim"} for i in range(options.robots)],
        "panorama_width": options.panorama_width,
        "max_panoramas": options.max_panoramas,
        "seed": k,
    }


async def _drive(server: ServeProcess, options: LoadOptions, log: Callable[[str], None]):
    httpx = optional("httpx")
    api_s: list[float] = []
    event_s: list[float] = []
    peaks = {"server": 0, "robots": 0}
    started_at = [float("inf")]
    done = asyncio.Event()
    async with httpx.AsyncClient(base_url=server.url, timeout=60) as client:
        ids = []
        for k in range(options.missions):
            response = await client.post("/api/missions", json=_body(options, k))
            if response.status_code != 201:
                raise RuntimeError(f"creating mission {k}: {response.status_code} {response.text}")
            ids.append(response.json()["id"])
        streams = [
            asyncio.create_task(
                _stream(f"{server.ws_url}/api/missions/{mid}/events", started_at, event_s)
            )
            for mid in ids
        ]
        await asyncio.sleep(1.0)  # the streams have replayed the creation events
        memory = asyncio.create_task(_watch_robots(server.proc.pid, peaks, done))
        started_at[0] = time.time()
        t0 = time.perf_counter()
        for mid in ids:
            (await client.post(f"/api/missions/{mid}/start")).raise_for_status()
        log(f"vantage: {len(ids)} missions of {options.robots} robots started")
        pollers = [
            asyncio.create_task(_poll(client, ids, api_s, done)) for _ in range(options.clients)
        ]
        statuses: dict[int, str] = {}
        while time.perf_counter() - t0 < options.timeout_s:
            missions = (await client.get("/api/missions")).json()
            statuses = {m["id"]: m["status"] for m in missions if m["id"] in ids}
            if all(s not in ("created", "running") for s in statuses.values()):
                break
            await asyncio.sleep(0.5)
        wall_s = time.perf_counter() - t0
        await asyncio.sleep(1.0)  # the last events reach their streams
        done.set()
        await asyncio.gather(*pollers, memory)
        for task in streams:
            task.cancel()
        await asyncio.gather(*streams, return_exceptions=True)
        panoramas = 0
        for mid in ids:
            panoramas += (await client.get(f"/api/missions/{mid}")).json()["panorama_count"]
    return api_s, event_s, peaks, statuses, wall_s, panoramas


def _ms(seconds: list[float], q: float) -> float | None:
    return round(float(np.percentile(np.array(seconds) * 1000, q)), 1) if seconds else None


def run_load(options: LoadOptions, log: Callable[[str], None] = lambda _m: None) -> dict:
    """Run the load benchmark; one result dict (latencies in ms, memory in MB)."""
    from server.bench.postgres import LocalPostgres

    with tempfile.TemporaryDirectory(prefix="vantage-load-") as tmp:
        cluster = None
        env = {"VANTAGE_SIM_TIME_SCALE": str(options.time_scale)}
        if options.database == "postgresql":
            cluster = LocalPostgres().start()
            env["VANTAGE_DATABASE_URL"] = cluster.new_database("load")
        elif options.database != "sqlite":
            env["VANTAGE_DATABASE_URL"] = options.database
        try:
            server = ServeProcess(Path(tmp), env).start(timeout_s=60)
            try:
                api_s, event_s, peaks, statuses, wall_s, panoramas = asyncio.run(
                    _drive(server, options, log)
                )
            finally:
                server.stop()
        finally:
            if cluster is not None:
                cluster.stop()
    backend = options.database if options.database in ("postgresql", "sqlite") else "url"
    return {
        "database": backend,
        "missions": options.missions,
        "robots_per_mission": options.robots,
        "world": options.world,
        "completed": sum(s == "completed" for s in statuses.values()),
        "statuses": sorted(set(statuses.values())),
        "panoramas": panoramas,
        "wall_seconds": round(wall_s, 1),
        "requests": len(api_s),
        "api_p50_ms": _ms(api_s, 50),
        "api_p95_ms": _ms(api_s, 95),
        "api_max_ms": _ms(api_s, 100),
        "events": len(event_s),
        "event_p50_ms": _ms(event_s, 50),
        "event_p95_ms": _ms(event_s, 95),
        "event_max_ms": _ms(event_s, 100),
        "server_rss_peak_mb": round(peaks["server"] / 2**20, 1),
        "robots_rss_peak_mb": round(peaks["robots"] / 2**20, 1),
    }
