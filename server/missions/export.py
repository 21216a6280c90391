"""A stored mission as archive members (SPEC 2.5): captures, metrics, map, panoramas, cloud."""

from __future__ import annotations

import json
from collections.abc import Iterator

from server import __version__
from server.explore.geometry import FREE
from server.explore.grid import AngleGrid
from server.explore.planners import grid_layers
from server.robots.protocol import PROTOCOL_VERSION
from server.robots.stitch import decode_color_png, decode_depth_png
from server.storage import crud
from server.storage.archive import Member, map_files, npy_bytes, zip_stream
from server.storage.pointcloud import VoxelCloud, back_project
from server.worlds.rosmap import write_map

ARCHIVE_VERSION = 1
VOXEL_M = 0.05


def _json(doc) -> bytes:
    return json.dumps(doc, indent=1).encode()


def mission_archive(service, mission_id: int, voxel_m: float = VOXEL_M) -> Iterator[bytes]:
    """The archive's bytes, streamed. Raises LookupError before the first byte if missing."""
    with service.sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        if mission is None:
            raise LookupError(f"no mission {mission_id}")
        robots = {r.id: r for r in mission.robots}
        # Only the small rows are loaded; images are read one at a time while streaming.
        panoramas = crud.list_panoramas(session, mission_id=mission_id)
        decisions = len(crud.list_decisions(session, mission_id=mission_id))
        session.expunge_all()
    world = service.catalog.get(mission.world)
    grid = AngleGrid(world.geometry, grid_layers(mission.planner))
    for p in panoramas:
        angles, ranges = crud.scan_arrays(p)
        grid.apply(grid.panorama_update(p.x, p.y, p.yaw, angles, ranges, p.z_max_m))
    states = grid.collapsed()
    res2 = world.geometry.resolution_m**2
    blobs = service.blobs

    captures = {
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
    wall = None
    if mission.started_at and mission.finished_at:
        wall = round((mission.finished_at - mission.started_at).total_seconds(), 2)
    metrics = {
        "version": __version__,
        "panoramas": len(panoramas),
        "area_covered_m2": round(float((states == FREE).sum()) * res2, 2),
        "path_length_m": [round(r.travelled_m, 2) for r in robots.values()],
        "bytes_shared": mission.bytes_shared,
        "messages_shared": mission.messages_shared,
        "bytes_per_panorama": round(mission.bytes_shared / max(1, len(panoramas)), 1),
        "decisions": decisions,
        "termination": mission.termination,
        "status": mission.status,
        "wall_seconds": wall,
    }
    maps = map_files(states, world.geometry, write_map)

    def members():
        yield Member("captures.json", lambda: [_json(captures)])
        yield Member("metrics.json", lambda: [_json(metrics)])
        for name, data in sorted(maps.items()):
            yield Member(f"map/{name}", lambda data=data: [data])
        yield Member("map/layers.npy", lambda: [npy_bytes(grid.log_odds)])
        for p in panoramas:
            folder = f"panoramas/{robots[p.robot_id].name}/{p.index}"
            meta = {
                "robot": robots[p.robot_id].name,
                "robot_index": robots[p.robot_id].index,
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
        yield Member("pointcloud.ply", cloud_chunks, False)

    def cloud_chunks():
        cloud = VoxelCloud(voxel_m)
        for p in panoramas:
            color = decode_color_png(blobs.get(p.color_sha256))
            depth = decode_depth_png(blobs.get(p.depth_sha256))
            cloud.add(
                *back_project(
                    color,
                    depth,
                    p.x,
                    p.y,
                    p.yaw,
                    p.meta.get("vertical_fov_deg", 45.0),
                    p.meta.get("camera_height_m", 0.5),
                )
            )
        yield from cloud.ply_chunks()

    def manifest(checksums: dict) -> dict:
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

    return zip_stream(members(), manifest)
