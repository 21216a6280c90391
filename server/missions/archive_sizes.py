"""How big a mission's archive is, before the operator downloads it.

A finished mission's archive no longer changes, so its exact size is counted once by
streaming it (cached by panorama count); a live mission gets an estimate: the stored PNGs
exactly, zip framing per member, and the derived files (map, layers, point cloud) from
their last build when there is one, from typical ratios otherwise.
"""

from __future__ import annotations

import threading
from pathlib import Path

from server.missions.export import FIXED_MEMBERS, MEMBERS_PER_PANORAMA, derived_dir, mission_archive
from server.storage import crud

MEMBER_FRAMING_BYTES = 180
"""Local header, zip64 extras, data descriptor and central directory entry, per member."""
PANORAMA_JSON_BYTES = 260
CAPTURE_JSON_BYTES = 70
FIXED_BYTES = 4096
"""metrics.json, manifest.json (before its checksums) and the zip's end records."""
MANIFEST_BYTES_PER_MEMBER = 140
PLY_BYTES_PER_PANORAMA = 15 * 20_000
"""A panorama adds about 20,000 new 5 cm voxels of 15 bytes (office runs: 15-25 k)."""
MAX_EXACT_BYTES = 512 * 1024 * 1024
"""Counting streams every byte (about 0.4 GB/s); larger archives are estimated."""


class ArchiveSizes:
    def __init__(self, service):
        self.service = service
        self._exact: dict[tuple[int, int, int], int] = {}
        self._lock = threading.Lock()

    def size(self, mission_id: int) -> dict:
        """{"bytes": int, "exact": bool}; LookupError for an unknown mission. Blocking."""
        with self.service.sessions() as session:
            mission = crud.get_mission(session, mission_id=mission_id)
            if mission is None:
                raise LookupError(f"no mission {mission_id}")
            n, last, png_bytes = crud.panorama_totals(session, mission_id=mission_id)
            final = self.service.is_final(mission.status)
            geometry = self.service.catalog.info(mission.world).geometry
        key = (mission_id, n, last)
        estimate = self._estimate(mission_id, n, last, png_bytes, geometry)
        if not final or estimate > MAX_EXACT_BYTES:
            return {"bytes": estimate, "exact": False}
        with self._lock:
            if key not in self._exact:
                self._exact[key] = sum(len(c) for c in mission_archive(self.service, mission_id))
            return {"bytes": self._exact[key], "exact": True}

    def _estimate(self, mission_id: int, n: int, last: int, png_bytes: int, geometry) -> int:
        members = MEMBERS_PER_PANORAMA * n + len(FIXED_MEMBERS)
        total = png_bytes + FIXED_BYTES + n * (PANORAMA_JSON_BYTES + CAPTURE_JSON_BYTES)
        total += members * (MEMBER_FRAMING_BYTES + MANIFEST_BYTES_PER_MEMBER)
        derived = self._latest_derived(mission_id)
        if derived is not None and derived.name.endswith(f"-{n}-{last}"):
            return total + sum(f.stat().st_size for f in derived.iterdir())
        cells = geometry.rows * geometry.cols
        # layers.npy deflates to about a tenth (mostly zeros), map.pgm to about a fiftieth.
        return total + n * PLY_BYTES_PER_PANORAMA + cells * 16 // 10 + cells // 50

    def _latest_derived(self, mission_id: int) -> Path | None:
        parent = derived_dir(self.service, mission_id, []).parent
        if not parent.is_dir():
            return None
        builds = [p for p in parent.glob(f"mission-{mission_id}-*") if p.is_dir()]
        return max(builds, key=lambda p: int(p.name.split("-")[2]), default=None)
