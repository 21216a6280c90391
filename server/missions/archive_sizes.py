"""How big a mission's archive is, before the operator downloads it.

A finished mission's archive no longer changes, so its exact size is counted once by
streaming it (cached by panorama count); a live mission gets an estimate: the stored PNGs
exactly, zip framing per member, and the derived files (map, layers, point cloud) from
their last build when there is one, from typical ratios otherwise. The optional MCAP and E57
members count their cached file when it is built, typical ratios otherwise.
"""

from __future__ import annotations

import threading
from pathlib import Path

from server.missions.export import (
    FIXED_MEMBERS,
    MEMBERS_PER_PANORAMA,
    derived_dir,
    exports_dir,
    mission_archive,
)
from server.missions.formats.files import EXTRA_FILES
from server.storage import crud

MEMBER_FRAMING_BYTES = 180
"""Local header, zip64 extras, data descriptor and central directory entry, per member."""
PANORAMA_JSON_BYTES = 650
"""<index>.json deflated, with its camera model and T_map_panorama (about 550 bytes)."""
CAPTURE_JSON_BYTES = 70
FIXED_BYTES = 6144
"""README.md (about 1.7 kB deflated), metrics.json, manifest.json (before its checksums)
and the zip's end records."""
MANIFEST_BYTES_PER_MEMBER = 140
PLY_BYTES_PER_PANORAMA = 15 * 20_000
"""A panorama adds about 20,000 new 5 cm voxels of 15 bytes (office runs: 15-25 k)."""
MAX_EXACT_BYTES = 512 * 1024 * 1024
"""Counting streams every byte (about 0.4 GB/s); larger archives are estimated."""
MCAP_BYTES_PER_CELL = 0.02
"""A /map message per panorama, zstd-compressed: mostly unknown or free runs."""
CLOUD_BYTES_PER_PANORAMA = 16 * 20_000
"""A panorama's points in the MCAP (16 B each) and the E57 (float32 x y z + rgb, about the
same), about 20,000 after the voxel filter."""


class ArchiveSizes:
    def __init__(self, service):
        self.service = service
        self._exact: dict[tuple[int, int, int], int] = {}
        self._lock = threading.Lock()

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
            geometry = self.service.catalog.info(mission.world).geometry
        key = (mission_id, n, last, include)
        estimate = self._estimate(mission_id, n, last, png_bytes, geometry)
        estimate += sum(self._extra(mission_id, n, last, png_bytes, geometry, k) for k in include)
        if estimate_only or not final or estimate > MAX_EXACT_BYTES:
            return {"bytes": estimate, "exact": False}
        with self._lock:
            if key not in self._exact:
                stream = mission_archive(self.service, mission_id, include=include)
                self._exact[key] = sum(len(c) for c in stream)
            return {"bytes": self._exact[key], "exact": True}

    def _extra(self, mission_id: int, n: int, last: int, png_bytes: int, geometry, kind) -> int:
        """An extra member's bytes: its cached file, or typical ratios."""
        name = f"mission-{mission_id}-{n}-{last}"
        folder = exports_dir(self.service, mission_id, []).parent / name
        path = folder / EXTRA_FILES[kind]
        framing = MEMBER_FRAMING_BYTES + MANIFEST_BYTES_PER_MEMBER
        if path.is_file():
            return path.stat().st_size + framing
        images = png_bytes if kind == "mcap" else png_bytes // 2  # E57: colour only
        maps = int(n * geometry.rows * geometry.cols * MCAP_BYTES_PER_CELL) if kind == "mcap" else 0
        return images + maps + n * CLOUD_BYTES_PER_PANORAMA + framing

    def _estimate(self, mission_id: int, n: int, last: int, png_bytes: int, geometry) -> int:
        members = MEMBERS_PER_PANORAMA * n + len(FIXED_MEMBERS)
        total = png_bytes + FIXED_BYTES + n * (PANORAMA_JSON_BYTES + CAPTURE_JSON_BYTES)
        total += members * (MEMBER_FRAMING_BYTES + MANIFEST_BYTES_PER_MEMBER)
        derived = self._latest_derived(mission_id)
        cells = geometry.rows * geometry.cols
        if derived is not None and derived.name.endswith(f"-{n}-{last}"):
            # The cloud is stored as is; the grids are deflated in the zip (below).
            ply = derived / "pointcloud.ply"
            return total + ply.stat().st_size + cells * 16 // 10 + cells // 50
        # layers.npy deflates to about a tenth (mostly zeros), map.pgm to about a fiftieth.
        return total + n * PLY_BYTES_PER_PANORAMA + cells * 16 // 10 + cells // 50

    def _latest_derived(self, mission_id: int) -> Path | None:
        parent = derived_dir(self.service, mission_id, []).parent
        if not parent.is_dir():
            return None
        builds = [p for p in parent.glob(f"mission-{mission_id}-*") if p.is_dir()]
        return max(builds, key=lambda p: int(p.name.split("-")[2]), default=None)
