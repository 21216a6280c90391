"""A stored mission as archive members (SPEC 2.5): captures, metrics, map, panoramas, cloud."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from server import __version__
from server.explore.geometry import FREE
from server.explore.registry import grid_layers
from server.missions.replay import replayed_grid, stored_panoramas
from server.robots.protocol import PROTOCOL_VERSION
from server.robots.stitch import decode_depth_png
from server.storage import crud
from server.storage.archive import Member, zip_stream
from server.storage.pointcloud import VoxelCloud, back_project, decode_rgb_png, pixel_stride
from server.worlds.rosmap import write_map

ARCHIVE_VERSION = 1
VOXEL_M = 0.05


def _json(doc) -> bytes:
    return json.dumps(doc, indent=1).encode()


FIXED_MEMBERS = (
    "captures.json",
    "metrics.json",
    "map/map.yaml",
    "map/map.pgm",
    "map/layers.npy",
    "pointcloud.ply",
)
"""The members every archive has, manifest.json aside."""
MEMBERS_PER_PANORAMA = 3
"""<index>_color.png, <index>_depth.png and <index>.json."""


def mission_archive(service, mission_id: int, voxel_m: float = VOXEL_M) -> Iterator[bytes]:
    """The archive's bytes, streamed. Raises LookupError before the first byte if missing."""
    with service.sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        if mission is None:
            raise LookupError(f"no mission {mission_id}")
        robots = {r.id: r for r in mission.robots}
        # Only the small rows are loaded; images are read one at a time while streaming.
        panoramas = stored_panoramas(session, mission_id)
        decisions = len(crud.list_decisions(session, mission_id=mission_id))
        session.expunge_all()
    derived = ensure_derived(service, mission, panoramas, voxel_m)
    area_m2 = json.loads((derived / "summary.json").read_text())["area_covered_m2"]
    captures = _captures_document(mission, robots, panoramas)
    metrics = _metrics_document(mission, robots, len(panoramas), decisions, area_m2)
    members = _members(service.blobs, derived, robots, panoramas, captures, metrics)
    return zip_stream(members, lambda checksums: _manifest(mission, robots, voxel_m, checksums))


def _captures_document(mission, robots: dict, panoramas) -> dict:
    """captures.json (SPEC 2.4), with each capture's robot name too."""
    return {
        "world": mission.world,
        "planner": mission.planner,
        "seed": mission.seed,
        "start": [[r.start_x, r.start_y] for r in robots.values()],
        "captures": [
            {
                "robot": robots[p.robot_id].index,
                "robot_name": robots[p.robot_id].name,
                "index": p.index,
                "x": round(p.x, 4),
                "y": round(p.y, 4),
                "yaw": round(p.yaw, 6),
                "t": round(p.t, 3),
            }
            for p in panoramas
        ],
        "termination": mission.termination,
    }


def _metrics_document(mission, robots: dict, panoramas: int, decisions: int, area_m2) -> dict:
    wall = None
    if mission.started_at and mission.finished_at:
        wall = round((mission.finished_at - mission.started_at).total_seconds(), 2)
    return {
        "version": __version__,
        "panoramas": panoramas,
        "area_covered_m2": area_m2,
        "path_length_m": [round(r.travelled_m, 2) for r in robots.values()],
        "bytes_shared": mission.bytes_shared,
        "messages_shared": mission.messages_shared,
        "bytes_per_panorama": round(mission.bytes_shared / max(1, panoramas), 1),
        "decisions": decisions,
        "termination": mission.termination,
        "status": mission.status,
        "wall_seconds": wall,
    }


def _members(blobs, derived: Path, robots: dict, panoramas, captures, metrics):
    """The archive's members in order (FIXED_MEMBERS and MEMBERS_PER_PANORAMA count them)."""
    yield Member("captures.json", lambda: [_json(captures)])
    yield Member("metrics.json", lambda: [_json(metrics)])
    for name in ("map.yaml", "map.pgm", "layers.npy"):
        yield Member(f"map/{name}", lambda name=name: read_chunks(derived / name))
    for p in panoramas:
        robot = robots[p.robot_id]
        folder = f"panoramas/{robot.name}/{p.index}"
        meta = {
            "robot": robot.name,
            "robot_index": robot.index,
            "index": p.index,
            "x": p.x,
            "y": p.y,
            "yaw": p.yaw,
            "t": p.t,
            "width": p.width,
            "height": p.height,
            **p.meta,
        }
        yield Member(f"{folder}_color.png", lambda p=p: [blobs.get(p.color_sha256)], False)
        yield Member(f"{folder}_depth.png", lambda p=p: [blobs.get(p.depth_sha256)], False)
        yield Member(f"{folder}.json", lambda meta=meta: [_json(meta)])
    yield Member("pointcloud.ply", lambda: read_chunks(derived / "pointcloud.ply"), False)


def _manifest(mission, robots: dict, voxel_m: float, checksums: dict) -> dict:
    return {
        "version": ARCHIVE_VERSION,
        "software_version": __version__,
        "protocol_version": PROTOCOL_VERSION,
        "mission": {
            "id": mission.id,
            "name": mission.name,
            "status": mission.status,
            "termination": mission.termination,
            "created_at": mission.created_at.isoformat(),
        },
        "parameters": {
            "world": mission.world,
            "planner": mission.planner,
            "seed": mission.seed,
            "panorama_width": mission.panorama_width,
            "max_panoramas": mission.max_panoramas,
            "robots": [
                {"name": r.name, "kind": r.kind, "start": [r.start_x, r.start_y]}
                for r in robots.values()
            ],
            "voxel_m": voxel_m,
            **mission.parameters,
        },
        "files": checksums,
    }


def read_chunks(path: Path, size: int = 1 << 20) -> Iterator[bytes]:
    with open(path, "rb") as f:
        while chunk := f.read(size):
            yield chunk


def derived_dir(service, mission_id: int, panoramas) -> Path:
    last = panoramas[-1].id if panoramas else 0
    return service.settings.data_dir / "derived" / f"mission-{mission_id}-{len(panoramas)}-{last}"


def prebuild(service, mission_id: int) -> Path:
    """Build a mission's derived files now (when it ends), so downloads only stream."""
    with service.sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        panoramas = stored_panoramas(session, mission_id)
        session.expunge_all()
    return ensure_derived(service, mission, panoramas)


def ensure_derived(service, mission, panoramas, voxel_m: float = VOXEL_M) -> Path:
    """The explored map, raw layers and point cloud of these panoramas, built once, on disk.

    Keyed by the panorama count and the last panorama's id, so a cache entry can never be
    stale; the live mission builds it when the mission ends, so downloads only stream.
    """
    folder = derived_dir(service, mission.id, panoramas)
    if (folder / "summary.json").exists():
        return folder
    world = service.catalog.get(mission.world)
    grid = replayed_grid(world.geometry, grid_layers(mission.planner), panoramas)
    states = grid.collapsed()
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    write_map(tmp / "map.yaml", states, world.geometry)
    np.save(tmp / "layers.npy", grid.log_odds)
    cloud = build_cloud(service.blobs, panoramas, voxel_m)
    with open(tmp / "pointcloud.ply", "wb") as f:
        for chunk in cloud.ply_chunks():
            f.write(chunk)
    area = float((states == FREE).sum()) * world.geometry.resolution_m**2
    summary = {"area_covered_m2": round(area, 2), "points": len(cloud), "voxel_m": voxel_m}
    (tmp / "summary.json").write_text(json.dumps(summary))
    try:
        tmp.rename(folder)
    except OSError:  # built concurrently by another request: keep theirs
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def build_cloud(blobs, panoramas, voxel_m: float, batch: int = 10) -> VoxelCloud:
    """Voxel cloud of every panorama; merged `batch` panoramas at a time (fewer sorts),
    so memory is the cloud plus one batch of points."""
    cloud = VoxelCloud(voxel_m)
    points, colors = [], []
    for k, p in enumerate(panoramas, start=1):
        color = decode_rgb_png(blobs.get(p.color_sha256))
        depth = decode_depth_png(blobs.get(p.depth_sha256))
        stride = pixel_stride(p.width, voxel_m, p.z_max_m)
        fov, height = p.meta.get("vertical_fov_deg", 45.0), p.meta.get("camera_height_m", 0.5)
        pts, cols = back_project(color, depth, p.x, p.y, p.yaw, fov, height, stride)
        points.append(pts)
        colors.append(cols)
        if k % batch == 0 or k == len(panoramas):
            cloud.add(np.concatenate(points), np.concatenate(colors))
            points, colors = [], []
    return cloud
