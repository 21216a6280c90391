"""A live mission's archive, member by member, kept up to date one panorama at a time.

The archive's size while a mission runs is counted, not guessed: the point cloud's occupied
5 cm voxels are collected as each panorama arrives (the same back-projection, stride and
voxel keys as the archive's own build, `export.build_cloud`), the team grid is replayed one
scan at a time (as `export.ensure_derived` replays it), and the map, layers and JSON members
are the archive's own documents, deflated as the zip deflates them. Only what cannot be known
without writing the archive is modelled: the checksums in manifest.json (random hex, the
same length) and the optional MCAP and E57 files (see `extras_bytes`).

The state is memory only; after a restart it is rebuilt from the stored panoramas the first
time it is asked for.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from server.explore.geometry import FREE
from server.explore.grid import AngleGrid
from server.explore.registry import grid_layers
from server.missions import export
from server.missions.formats.files import EXTRA_FILES
from server.missions.formats.readme import archive_readme
from server.missions.parameters import options_document, planner_options
from server.missions.replay import StoredPanorama, replay
from server.storage.archive import map_files, npy_bytes
from server.storage.pointcloud import PLY_VERTEX, VoxelCloud
from server.worlds.rosmap import write_map

ZIP_END_BYTES = 22
"""The end of central directory record."""
MEMBER_BYTES = 120
"""A member's zip framing besides its name, which it carries twice: local header (30) with
its zip64 extra (20), data descriptor (24) and central directory entry (46)."""


def deflated_size(data: bytes) -> int:
    """The bytes `data` takes in the zip (zipfile's deflate: default level, raw stream)."""
    z = zlib.compressobj(zlib.Z_DEFAULT_COMPRESSION, zlib.DEFLATED, -15)
    return len(z.compress(data)) + len(z.flush())


def member_framing(name: str) -> int:
    return MEMBER_BYTES + 2 * len(name.encode())


@dataclass
class LiveCloud:
    """What a mission's stored panoramas have added so far, in capture order."""

    grid: AngleGrid
    ids: list[int] = field(default_factory=list)
    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Sorted occupied voxel keys of pointcloud.ply."""
    points: dict[int, int] = field(default_factory=dict)
    """Panorama id -> its own voxel count (what the MCAP and E57 hold of it)."""
    problems: list[dict] = field(default_factory=list)
    derived: tuple[int, dict[str, int], float] | None = None
    """(panorama count, deflated sizes of map/*, area covered m2) of the last count asked."""

    def add(self, blobs, panoramas: list[StoredPanorama], voxel_m: float) -> None:
        """Take in the panoramas not seen yet (a list that is not this one's continuation,
        which a mission's stored panoramas never are, starts over)."""
        if self.ids != [p.id for p in panoramas[: len(self.ids)]]:
            fresh = LiveCloud(AngleGrid(self.grid.geometry, self.grid.layers))
            self.__dict__.update(fresh.__dict__)
        new = panoramas[len(self.ids) :]
        for _ in replay(self.grid, new):
            pass
        for p in new:
            cloud, problems = export.build_cloud(blobs, [p], voxel_m)
            self.keys = np.union1d(self.keys, cloud.keys)
            self.points[p.id] = len(cloud)
            self.problems += problems
            self.ids.append(p.id)

    def ply_bytes(self) -> int:
        """pointcloud.ply's exact size: its header for this many vertices, 15 B each."""
        cloud = VoxelCloud()
        cloud.keys = self.keys  # the header only needs the count
        return len(next(cloud.ply_chunks())) + len(self.keys) * PLY_VERTEX.itemsize

    def derived_sizes(self) -> tuple[dict[str, int], float]:
        """({"map/map.yaml": deflated bytes, "map/map.pgm", "map/layers.npy"}, area m2) of the
        grid as it is now (cached per panorama count)."""
        if self.derived is None or self.derived[0] != len(self.ids):
            states = self.grid.collapsed()
            files = map_files(states, self.grid.geometry, write_map)
            files["layers.npy"] = npy_bytes(self.grid.log_odds)
            sizes = {f"map/{name}": deflated_size(data) for name, data in files.items()}
            area = float((states == FREE).sum()) * self.grid.geometry.resolution_m**2
            self.derived = (len(self.ids), sizes, round(area, 2))
        return self.derived[1], self.derived[2]


def new_cloud(service, mission) -> LiveCloud:
    geometry = service.catalog.info(mission.world).geometry
    return LiveCloud(AngleGrid(geometry, grid_layers(mission.planner)))


def archive_bytes(
    service,
    live: LiveCloud,
    mission,
    robots: dict,
    panoramas,
    png_sizes: dict,
    decisions: int,
    extras: dict[str, int] | None = None,
) -> int:
    """The archive's size: the members export.mission_archive would stream now, with their
    zip framing. png_sizes: {digest: bytes} of the stored images; extras: {"mcap" or "e57":
    bytes of that file} of the `include` extras."""
    extras = extras or {}
    voxel_m = export.VOXEL_M
    derived, area = live.derived_sizes()
    missing = {
        digest
        for p in panoramas
        for digest in (p.color_sha256, p.depth_sha256)
        if not service.blobs.exists(digest)
    }
    captures = export._captures_document(mission, robots, panoramas)
    metrics = export._metrics_document(mission, robots, len(panoramas), decisions, area)
    options = options_document(planner_options(mission.parameters, mission.planner))
    readme = archive_readme(
        {k: getattr(mission, k) for k in ("id", "name", "world", "planner", "status")}
        | {"termination": mission.termination},
        [r.name for r in robots.values()],
        [(p.width, p.height, *export._camera(p)) for p in panoramas],
        options,
        tuple(extras),
    ).encode()
    total = ZIP_END_BYTES + member_framing("README.md") + deflated_size(readme)
    checksums = {"README.md": _checksum("README.md", len(readme))}
    images = {
        f"{export._folder(robots[p.robot_id], p)}_{which}.png": digest
        for p in panoramas
        for which, digest in (("color", p.color_sha256), ("depth", p.depth_sha256))
    }
    members = export._members(service.blobs, Path(), robots, panoramas, captures, metrics, missing)
    for member in members:
        name = member.name
        if name in derived:
            stored, raw = derived[name], derived[name]  # raw size: digits only
        elif name == "pointcloud.ply":
            stored = raw = live.ply_bytes()
        elif name.endswith(".png"):
            stored = raw = png_sizes.get(images[name], 0)
        else:
            data = b"".join(member.chunks())
            stored, raw = deflated_size(data), len(data)
        total += member_framing(name) + stored
        checksums[name] = _checksum(name, raw)
    for kind, size in extras.items():
        name = EXTRA_FILES[kind]
        total += member_framing(name) + size
        checksums[name] = _checksum(name, size)
    problems = export._problems(robots, panoramas, live.problems, missing)
    manifest = export._manifest(mission, robots, voxel_m, checksums, problems, options)
    text = json.dumps(manifest, indent=1).encode()
    return total + member_framing("manifest.json") + deflated_size(text)


def _checksum(name: str, size: int) -> dict:
    """A manifest entry of the right length: a digest is 64 hex digits whatever it is."""
    return {"sha256": hashlib.sha256(name.encode()).hexdigest(), "bytes": size}
