"""Export measurements for docs/benchmarks.md ("Exports"): `vantage bench export`.

With --run DIR: MCAP and E57 of a `vantage explore` folder, each timed with its peak memory
growth. --stored: a stored mission, exported from storage (the map replayed after every
panorama) and its zip streamed plain and with both extras (already cached), in MB/s with
peak RSS growth; the mission is the run folder's panoramas stored as a server stores them
(their scans the depth panoramas' horizon rows), or without --run a 100-panorama office
mission at W = 2048 as server.bench.storage builds it.
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from server.bench.storage import _rss_mb, _store_mission


class _PeakRss:
    """Samples this process's RSS every 20 ms while a block runs."""

    def __enter__(self):
        self.start = self.peak = _rss_mb()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, _rss_mb())

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_mb())

    @property
    def growth_mb(self) -> float:
        return round(self.peak - self.start, 1)


def _timed(fn: Callable[[], object]) -> dict:
    with _PeakRss() as rss:
        t0, cpu0 = time.perf_counter(), time.process_time()
        fn()
        seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    # CPU seconds too: on a shared, loaded machine wall time mostly measures the others.
    return {
        "seconds": round(seconds, 2),
        "cpu_seconds": round(cpu, 2),
        "rss_growth_mb": rss.growth_mb,
    }


def bench_run_folder(run: Path, log) -> dict:
    """{"panoramas", "mcap": {...}, "e57": {...}} for a run folder, files in a temp dir."""
    from server.missions.formats.files import write_format
    from server.missions.formats.source import from_folder

    record = from_folder(run)
    out: dict = {"run": str(run), "panoramas": len(record.panoramas), "robots": len(record.robots)}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("mcap", "e57"):
            path = Path(tmp) / f"mission.{kind}"
            out[kind] = _timed(lambda kind=kind, path=path: write_format(record, kind, path))
            out[kind]["mb"] = round(path.stat().st_size / 1e6, 1)
            log(f"{kind}: {out[kind]}")
    return out


def _stream(chunks) -> dict:
    total = 0
    with _PeakRss() as rss, open(os.devnull, "wb") as sink:
        t0, cpu0 = time.perf_counter(), time.process_time()
        for chunk in chunks:
            total += len(chunk)
            sink.write(chunk)
        seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    return {
        "mb": round(total / 1e6, 1),
        "seconds": round(seconds, 2),
        "mb_per_s": round(total / seconds / 1e6, 1),
        "mb_per_cpu_s": round(total / cpu / 1e6, 1),
        "rss_growth_mb": rss.growth_mb,
    }


def _store_run(service, sessions, run: Path) -> int:
    """A run folder's mission in the database and blob store, as the server would keep it."""
    from server.missions.formats.source import from_folder, horizon_scan
    from server.robots.protocol import encode_scan
    from server.storage.models import Mission, Panorama, Robot

    record = from_folder(run)
    with sessions() as session:
        mission = Mission(name=run.name, world=record.world, planner=record.planner,
                          status="completed", panorama_width=record.panoramas[0].width,
                          parameters={"planner_options": record.planner_options})  # fmt: skip
        robots = {}
        for r in record.robots:
            robots[r.name] = Robot(index=r.index, name=r.name, kind="sim", token_sha256="0" * 64,
                                   start_x=r.start_xy[0], start_y=r.start_xy[1],
                                   x=r.start_xy[0], y=r.start_xy[1])  # fmt: skip
            mission.robots.append(robots[r.name])
        session.add(mission)
        session.flush()
        for p in record.panoramas:
            color, depth = p.color_png(), p.depth_png()
            session.add(
                Panorama(
                    mission_id=mission.id,
                    robot_id=robots[p.robot].id,
                    index=p.index,
                    x=p.x,
                    y=p.y,
                    yaw=p.yaw,
                    t=p.t,
                    width=p.width,
                    height=p.height,
                    meta={
                        "vertical_fov_deg": p.vertical_fov_deg,
                        "camera_height_m": p.camera_height_m,
                    },
                    color_sha256=service.blobs.put(color),
                    depth_sha256=service.blobs.put(depth),
                    color_bytes=len(color),
                    depth_bytes=len(depth),
                    scan=encode_scan(*horizon_scan(p)),
                    z_max_m=p.z_max_m,
                )
            )
        session.commit()
        return mission.id


def bench_stored(log, run: Path | None = None, width: int = 2048) -> dict:
    """A stored mission exported from storage and its archive streamed."""
    from server.bench.storage import PANORAMAS
    from server.missions.export import ensure_derived, export_path, mission_archive
    from server.missions.replay import stored_panoramas
    from server.missions.service import MissionService
    from server.settings import Settings
    from server.storage.blobs import BlobStore
    from server.storage.db import make_engine, migrate, session_factory
    from server.storage.models import Mission

    out: dict = {"panoramas": PANORAMAS, "width": width}
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp))
        migrate(settings.database_url)
        engine = make_engine(settings.database_url)
        sessions = session_factory(engine)
        service = MissionService(settings, sessions, BlobStore(settings.blob_dir))
        if run is None:
            mission_id = _store_mission(service, sessions, width)
        else:
            mission_id = _store_run(service, sessions, run)
            with sessions() as session:
                out["panoramas"] = len(stored_panoramas(session, mission_id))
                out["width"] = session.get(Mission, mission_id).panorama_width
        with sessions() as session:
            ensure_derived(
                service, session.get(Mission, mission_id), stored_panoramas(session, mission_id)
            )
        for kind in ("mcap", "e57"):
            out[kind] = _timed(lambda kind=kind: export_path(service, mission_id, kind))
            log(f"{kind} from storage: {out[kind]}")
        for key, include in (("archive", ()), ("archive_with_extras", ("mcap", "e57"))):
            out[key] = _stream(mission_archive(service, mission_id, include=include))
            estimate = service.archive_sizes.size(mission_id, include, estimate_only=True)
            out[key]["estimate_error"] = round(estimate["bytes"] / (out[key]["mb"] * 1e6) - 1, 3)
            log(f"{key}: {out[key]}")
        engine.dispose()
    return out
