"""Storage measurements for docs/storage.md: `python -m server.bench.storage [blobs|archive]`.

blobs: 100 panorama-sized PNG pairs written as SQLite blobs vs the content-addressed store,
each committed (synchronous=FULL) one by one as the server does. archive: a 100-panorama
mission at W = 2048 streamed through mission_archive, with throughput and peak memory.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from sqlalchemy import Column, Integer, LargeBinary, MetaData, String, Table, insert

from server.storage.blobs import BlobStore
from server.storage.db import make_engine

PANORAMAS = 100


def _render_pngs(width: int) -> tuple[bytes, bytes, object]:
    from server.robots.camera import Camera
    from server.robots.sensing import SimulatedSensor
    from server.robots.stitch import encode_color_png, encode_depth_png
    from server.worlds.world import load_world

    world = load_world("office")
    obs = SimulatedSensor(world, Camera(), width).observe(*world.starts[0], 0.0)
    return encode_color_png(obs.panorama), encode_depth_png(obs.panorama), obs


def _variants(data: bytes, k: int) -> bytes:
    # Distinct contents of the same size, so the content-addressed store cannot deduplicate.
    return data[:-8] + k.to_bytes(8, "little")


def _rss_mb() -> float:
    """Current resident memory (Linux /proc), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def _write_blobs(root: Path, mode: str, color: bytes, depth: bytes) -> float:
    """Write PANORAMAS pairs, one commit each, as blobs or as content-addressed files; s."""
    engine = make_engine(f"sqlite:///{root / 'db.sqlite3'}")
    meta = MetaData()
    table = Table(
        "p",
        meta,
        Column("id", Integer, primary_key=True),
        Column("color", LargeBinary),
        Column("depth", LargeBinary),
        Column("color_sha", String),
        Column("depth_sha", String),
    )
    meta.create_all(engine)
    store = BlobStore(root / "blobs")
    t0 = time.perf_counter()
    for k in range(PANORAMAS):
        c, d = _variants(color, k), _variants(depth, k)
        with engine.begin() as conn:
            if mode == "sqlite_blob":
                conn.execute(insert(table).values(color=c, depth=d))
            else:
                conn.execute(insert(table).values(color_sha=store.put(c), depth_sha=store.put(d)))
    seconds = time.perf_counter() - t0
    engine.dispose()
    return seconds


def bench_blobs(width: int = 2048) -> dict:
    color, depth, _ = _render_pngs(width)
    out = {"width": width, "color_png_bytes": len(color), "depth_png_bytes": len(depth)}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("sqlite_blob", "content_addressed"):
            root = Path(tmp) / mode
            root.mkdir()
            seconds = _write_blobs(root, mode, color, depth)
            db_bytes = sum(f.stat().st_size for f in root.glob("db.sqlite3*"))
            blob_bytes = sum(f.stat().st_size for f in (root / "blobs").rglob("*") if f.is_file())
            total = PANORAMAS * (len(color) + len(depth))
            out[mode] = {
                "seconds": round(seconds, 3),
                "mb_per_s": round(total / seconds / 1e6, 1),
                "db_mb": round(db_bytes / 1e6, 1),
                "blob_mb": round(blob_bytes / 1e6, 1),
            }
    return out


def _store_mission(service, sessions, width: int) -> int:
    """A completed office mission of PANORAMAS distinct panoramas in the database; its id."""
    from server.robots.protocol import encode_scan
    from server.storage.models import Mission, Panorama, Robot

    color, depth, obs = _render_pngs(width)
    with sessions() as session:
        mission = Mission(
            name="bench",
            world="office",
            planner="angle",
            status="completed",
            panorama_width=width,
            parameters={},
        )
        robot = Robot(
            index=0, name="r", kind="sim", token_sha256="0" * 64, start_x=0, start_y=0, x=0, y=0
        )
        mission.robots.append(robot)
        session.add(mission)
        session.flush()
        rng = np.random.default_rng(0)
        for k in range(PANORAMAS):
            c, d = _variants(color, k), _variants(depth, k)
            session.add(
                Panorama(
                    mission_id=mission.id,
                    robot_id=robot.id,
                    index=k,
                    x=float(obs.panorama.x + rng.uniform(-3, 3)),
                    y=float(obs.panorama.y),
                    yaw=0.0,
                    t=float(k),
                    width=width,
                    height=obs.panorama.height,
                    meta={"vertical_fov_deg": 45.0, "camera_height_m": 0.5},
                    color_sha256=service.blobs.put(c),
                    depth_sha256=service.blobs.put(d),
                    color_bytes=len(c),
                    depth_bytes=len(d),
                    scan=encode_scan(obs.angles_rad, obs.ranges_m),
                    z_max_m=4.5,
                )
            )
        session.commit()
        return mission.id


def _derive(service, sessions, mission_id: int) -> tuple[float, float]:
    """Build the map and point cloud an archive needs: (seconds, RSS growth MB)."""
    from server.missions.export import ensure_derived
    from server.missions.replay import stored_panoramas
    from server.storage.models import Mission

    with sessions() as session:
        mission = session.get(Mission, mission_id)
        t0 = time.perf_counter()
        rss0 = _rss_mb()
        ensure_derived(service, mission, stored_panoramas(session, mission_id))
        return time.perf_counter() - t0, _rss_mb() - rss0


def _stream_archive(service, mission_id: int) -> dict:
    """Stream the mission's archive to /dev/null: size, time, first byte and peak RSS."""
    from server.missions.export import mission_archive

    rss0 = peak = _rss_mb()
    t0 = time.perf_counter()
    total = 0
    first = None
    with open(os.devnull, "wb") as sink:
        for chunk in mission_archive(service, mission_id):
            first = first or time.perf_counter() - t0
            total += len(chunk)
            sink.write(chunk)
            peak = max(peak, _rss_mb())
    seconds = time.perf_counter() - t0
    return {
        "archive_mb": round(total / 1e6, 1),
        "seconds": round(seconds, 2),
        "mb_per_s": round(total / seconds / 1e6, 1),
        "first_byte_s": round(first or 0, 2),
        "rss_growth_mb": round(peak - rss0, 1),
    }


def bench_archive(width: int = 2048) -> dict:
    """Stream a stored 100-panorama mission's archive; MB/s and peak RSS growth."""
    from server.missions.service import MissionService
    from server.settings import Settings
    from server.storage.db import migrate, session_factory

    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp))
        migrate(settings.database_url)
        engine = make_engine(settings.database_url)
        sessions = session_factory(engine)
        service = MissionService(settings, sessions, BlobStore(settings.blob_dir))
        mission_id = _store_mission(service, sessions, width)
        derive_s, derive_rss = _derive(service, sessions, mission_id)
        streamed = _stream_archive(service, mission_id)
        engine.dispose()
    return {
        "panoramas": PANORAMAS,
        "width": width,
        **streamed,
        "derive_seconds": round(derive_s, 2),
        "derive_rss_growth_mb": round(derive_rss, 1),
    }


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "blobs"
    print(json.dumps(bench_blobs() if what == "blobs" else bench_archive()))
