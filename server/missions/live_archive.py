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
import zstandard

from server.explore.geometry import FREE
from server.explore.grid import AngleGrid
from server.explore.registry import grid_layers
from server.missions import export
from server.missions.formats import mcap_export, ros2, source
from server.missions.formats.files import EXTRA_FILES
from server.missions.formats.readme import archive_readme
from server.missions.formats.source import PanoramaRecord
from server.missions.parameters import options_document, planner_options
from server.missions.replay import StoredPanorama, replay
from server.storage.archive import map_files, npy_bytes
from server.storage.pointcloud import PLY_VERTEX, VoxelCloud
from server.worlds.rosmap import write_map

MCAP_CHUNK_BYTES = 4 << 20
"""mcap_export's chunk size: a chunk is closed once its records pass it."""
MCAP_RECORD_BYTES = 31
"""A message record's opcode, length, channel, sequence and two times."""
MCAP_CHANNEL_BYTES = 97
MCAP_INDEX_BYTES = 16
"""A message's entry in its chunk's message index."""
MCAP_FILE_BYTES = 1115
"""Magic, header, metadata, chunk index, statistics, summary offsets and footer."""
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


class McapChunks:
    """mission.mcap's size, written as mcap_export writes it: its messages come through the
    `_Bag.write` interface from mcap_export's own functions (a panorama's /tf, images,
    points and /scan, the map after it, the goals and candidates). A chunk is one zstd frame
    (mcap's writer, level 3) of its records, closed once they pass 4 MB; the open one is
    compressed when asked. Outside the chunks: each schema, each channel, a message index
    entry per message, and the header, statistics and footer."""

    def __init__(self):
        self.closed = 0
        """Compressed bytes of the finished chunks."""
        self._records: list[bytes] = []
        self._fed = 0
        self._open: int | None = 0
        self.outside = MCAP_FILE_BYTES
        self._topics: set[str] = set()
        self._types: set[str] = set()

    def write(self, topic: str, type_name: str, stamp_ns: int, data: bytes) -> None:
        records = [bytes(MCAP_RECORD_BYTES), data]
        if type_name not in self._types:  # a schema record, in the chunk and in the summary
            self._types.add(type_name)
            schema = (ros2.schema_name(type_name) + ros2.message_definition(type_name)).encode()
            records.append(schema)
            self.outside += len(schema)
        if topic not in self._topics:
            self._topics.add(topic)
            records.append(topic.encode())
            self.outside += MCAP_CHANNEL_BYTES
        self.outside += MCAP_INDEX_BYTES
        self._records += records
        self._fed += sum(map(len, records))
        self._open = None
        if self._fed > MCAP_CHUNK_BYTES:
            self.closed += len(zstandard.compress(b"".join(self._records)))
            self._records, self._fed, self._open = [], 0, 0

    def __len__(self) -> int:
        if self._open is None:
            self._open = len(zstandard.compress(b"".join(self._records)))
        return self.closed + self._open + self.outside


class LiveMcap:
    """mission.mcap so far: its own replay of the grid (the map after each panorama), the
    panoramas' records and the goals written, kept only once the extras are asked for."""

    def __init__(self, geometry, layers: int):
        self.grid = AngleGrid(geometry, layers)
        self.chunks = McapChunks()
        self.records: list[PanoramaRecord] = []
        self.goals = 0

    def add(self, blobs, robots: dict, panoramas, by_robot: dict[str, list], voxel_m: float):
        """The panoramas and decisions ({robot: [record]}) not written yet, as write_mcap
        writes them: each panorama's messages, then the map after it."""
        for p in panoramas[len(self.records) :]:
            for _ in replay(self.grid, [p]):
                pass
            robot = robots[p.robot_id]
            record = PanoramaRecord(
                robot.name,
                robot.index,
                p.index,
                p.x,
                p.y,
                p.yaw,
                p.t,
                p.width,
                p.height,
                *export._camera(p),
                p.z_max_m,
                p.angles,
                p.ranges,
                *_readers(blobs, p),
            )
            self.records.append(record)
            mcap_export._write_panorama(self.chunks, record, voxel_m)
            stamp = mcap_export._ns(p.t)
            grid = ros2.occupancy_grid(stamp, self.grid.collapsed(), self.grid.geometry)
            self.chunks.write("/map", mcap_export.TYPES["map"], stamp, grid)
        goals = source._goals(by_robot, self.records)
        for goal in goals[self.goals :]:
            mcap_export._write_goal(self.chunks, goal)
        self.goals = max(self.goals, len(goals))

    def __len__(self) -> int:
        return len(self.chunks)


@dataclass
class LiveCloud:
    """What a mission's stored panoramas have added so far, in capture order."""

    grid: AngleGrid
    ids: list[int] = field(default_factory=list)
    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Sorted occupied voxel keys of pointcloud.ply."""
    points: dict[int, int] = field(default_factory=dict)
    """Panorama id -> its own voxel count (what the E57 holds of it)."""
    problems: list[dict] = field(default_factory=list)
    mcap: LiveMcap | None = None
    derived: tuple[int, dict[str, int], float] | None = None
    """(panorama count, deflated sizes of map/*, area covered m2) of the last count asked."""

    def add(self, blobs, panoramas: list[StoredPanorama], voxel_m: float) -> None:
        """Take in the panoramas not seen yet (a list that is not this one's continuation,
        which a mission's stored panoramas never are, starts over)."""
        if self.ids != [p.id for p in panoramas[: len(self.ids)]]:
            fresh = LiveCloud(AngleGrid(self.grid.geometry, self.grid.layers))
            self.__dict__.update(fresh.__dict__)
        for p in panoramas[len(self.ids) :]:
            for _ in replay(self.grid, [p]):
                pass
            cloud, problems = export.build_cloud(blobs, [p], voxel_m)
            self.keys = merged(self.keys, cloud.keys)
            self.points[p.id] = len(cloud)
            self.problems += problems
            self.ids.append(p.id)

    def add_to_mcap(self, blobs, robots: dict, panoramas, by_robot: dict, voxel_m: float):
        if self.mcap is None:
            self.mcap = LiveMcap(self.grid.geometry, self.grid.layers)
        self.mcap.add(blobs, robots, panoramas, by_robot, voxel_m)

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


def _readers(blobs, p: StoredPanorama):
    """The panorama's image readers for its record; none when an image is missing (the
    MCAP is counted without its images: an estimate must not fail on a missing file)."""
    if not (blobs.exists(p.color_sha256) and blobs.exists(p.depth_sha256)):
        return None, None
    return (lambda: blobs.get(p.color_sha256)), (lambda: blobs.get(p.depth_sha256))


def merged(keys: np.ndarray, new: np.ndarray) -> np.ndarray:
    """The sorted union of two sorted arrays of distinct keys, in O(len(keys) + len(new))
    besides the search (np.union1d sorts everything again: 0.2 s a panorama at W = 2048)."""
    if not len(keys):
        return new
    at = np.searchsorted(keys, new)
    fresh = new[keys[np.minimum(at, len(keys) - 1)] != new]
    return np.insert(keys, np.searchsorted(keys, fresh), fresh)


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
