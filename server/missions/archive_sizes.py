"""How big a mission's archive is, before the operator downloads it.

A finished mission's archive no longer changes, so its exact size is counted once by
streaming it (cached by panorama count). A live mission's is counted member by member from
state kept one panorama at a time (server/missions/live_archive.py): the stored PNGs, the
point cloud's occupied voxels, the replayed map and layers and the JSON documents, deflated
as the zip deflates them: within a few bytes of the streamed archive at any panorama count
and width (docs/console.md). The optional members count their cached file when it is built;
otherwise the MCAP is written message by message into zstd chunks as they come, and the E57
is modelled from each panorama's own voxel count (within 1 %).
"""

from __future__ import annotations

import threading

from sqlalchemy import select

from server.missions import live_archive
from server.missions.export import exports_dir, mission_archive
from server.missions.formats.files import EXTRA_FILES
from server.missions.replay import stored_panoramas
from server.storage import crud
from server.storage.models import Panorama

MAX_EXACT_BYTES = 512 * 1024 * 1024
"""Counting streams every byte (about 0.4 GB/s); larger archives are estimated."""
# The E57's ratios, fitted on the lab at W = 128 and 512 (1-7 panoramas) and checked on the
# office at W = 256 (within 1 %): its colour PNGs as they are, each panorama's own voxels.
E57_BYTES_PER_POINT = 15.1
"""float32 x y z, three colour bytes and the invalid-state byte, with the page CRCs."""
E57_BYTES_PER_PANORAMA = 4500
"""A scan's and its image's XML and the padding of their binary sections."""
E57_FIXED_BYTES = 1300


class ArchiveSizes:
    def __init__(self, service):
        self.service = service
        self._exact: dict[tuple[int, int, int, tuple[str, ...]], int] = {}
        self._live: dict[int, live_archive.LiveCloud] = {}
        self._lock = threading.Lock()
        self._live_lock = threading.Lock()

    def size(
        self, mission_id: int, include: tuple[str, ...] = (), estimate_only: bool = False
    ) -> dict:
        """{"bytes": int, "exact": bool} of the archive with the `include` extras
        ("mcap", "e57"); LookupError for an unknown mission. Blocking; the exact count of a
        finished mission with extras builds them (then cached). estimate_only: never count
        (what a live mission gets)."""
        with self.service.sessions() as session:
            mission = crud.get_mission(session, mission_id=mission_id)
            if mission is None:
                raise LookupError(f"no mission {mission_id}")
            n, last, png_bytes = crud.panorama_totals(session, mission_id=mission_id)
            final = self.service.is_final(mission.status)
        key = (mission_id, n, last, include)
        if final and not estimate_only and png_bytes <= MAX_EXACT_BYTES:
            with self._lock:
                if key not in self._exact:
                    stream = mission_archive(self.service, mission_id, include=include)
                    self._exact[key] = sum(len(c) for c in stream)
                with self._live_lock:
                    self._live.pop(mission_id, None)  # it will not change again
                return {"bytes": self._exact[key], "exact": True}
        return {"bytes": self._estimate(mission_id, include), "exact": False}

    def _estimate(self, mission_id: int, include: tuple[str, ...]) -> int:
        with self.service.sessions() as session:
            mission = crud.get_mission(session, mission_id=mission_id)
            if mission is None:
                raise LookupError(f"no mission {mission_id}")
            robots = {r.id: r for r in mission.robots}
            panoramas = stored_panoramas(session, mission_id)
            rows = session.execute(
                select(
                    Panorama.color_sha256,
                    Panorama.color_bytes,
                    Panorama.depth_sha256,
                    Panorama.depth_bytes,
                ).where(Panorama.mission_id == mission_id)
            ).all()
            by_robot: dict[str, list] = {}
            decisions = crud.list_decisions(session, mission_id=mission_id)
            for d in decisions:
                by_robot.setdefault(robots[d.robot_id].name, []).append(d.record)
            session.expunge_all()
        png_sizes = {d: b for c, cb, dd, db in rows for d, b in ((c, cb), (dd, db))}
        with self._live_lock:  # one update at a time; a panorama is taken in once
            live = self._live.get(mission_id)
            if live is None:
                live = self._live[mission_id] = live_archive.new_cloud(self.service, mission)
            voxel_m = live_archive.export.VOXEL_M
            live.add(self.service.blobs, panoramas, voxel_m)
            if "mcap" in include:
                live.add_to_mcap(self.service.blobs, robots, panoramas, by_robot, voxel_m)
            extras = {
                kind: self._extra(mission_id, panoramas, kind, png_sizes, live) for kind in include
            }
            return live_archive.archive_bytes(
                self.service, live, mission, robots, panoramas, png_sizes, len(decisions), extras
            )

    def _extra(self, mission_id: int, panoramas, kind: str, png_sizes: dict, live) -> int:
        """An extra file's bytes: its cached file, or per-point and per-image ratios."""
        path = exports_dir(self.service, mission_id, panoramas) / EXTRA_FILES[kind]
        if path.is_file():
            return path.stat().st_size
        n, points = len(panoramas), sum(live.points.values())
        color = sum(png_sizes.get(p.color_sha256, 0) for p in panoramas)
        if kind == "mcap":
            return len(live.mcap)
        modelled = points * E57_BYTES_PER_POINT + n * E57_BYTES_PER_PANORAMA + E57_FIXED_BYTES
        return color + int(modelled)
