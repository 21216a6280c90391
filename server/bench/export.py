"""Export measurements for docs/benchmarks.md ("Exports"): `vantage bench export`.

With --run DIR: MCAP and E57 of a `vantage explore` folder, each timed with its peak memory
growth. Without: a stored 100-panorama office mission at W = 2048 (as server.bench.storage
builds it), exported from storage (the map replayed after every panorama) and its zip
streamed plain and with both extras (already cached), in MB/s with peak RSS growth.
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


def bench_stored(log, width: int = 2048) -> dict:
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
        mission_id = _store_mission(service, sessions, width)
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
