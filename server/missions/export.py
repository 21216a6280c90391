"""A stored mission as archive members (SPEC 2.5): a README, captures, metrics, map,
panoramas with their camera models, cloud, and optionally MCAP and E57 exports."""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from server import __version__
from server.explore.geometry import FREE
from server.explore.registry import grid_layers
from server.missions.formats.camera import panorama_documents
from server.missions.formats.files import EXTRA_FILES, cached_format
from server.missions.formats.readme import archive_readme
from server.missions.parameters import options_document, planner_options
from server.missions.replay import replayed_grid, stored_panoramas
from server.robots.protocol import PROTOCOL_VERSION
from server.robots.stitch import decode_depth_png
from server.storage import crud
from server.storage.archive import Member, zip_stream
from server.storage.pointcloud import VoxelCloud, back_project, decode_rgb_png, pixel_stride
from server.worlds.errors import without_addresses
from server.worlds.rosmap import write_map

ARCHIVE_VERSION = 1
VOXEL_M = 0.05
log = logging.getLogger("vantage.missions")


def _json(doc) -> bytes:
    return json.dumps(doc, indent=1).encode()


FIXED_MEMBERS = (
    "README.md",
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


def mission_archive(
    service, mission_id: int, voxel_m: float = VOXEL_M, include: tuple[str, ...] = ()
) -> Iterator[bytes]:
    """The archive's bytes, streamed. Raises LookupError before the first byte if missing.

    A stored image that is missing or cannot be decoded does not stop it (see `problems`).
    include: extras from formats.files.EXTRA_FILES ("mcap", "e57"), built (once, cached)
    while the archive streams, so the first bytes go out at once.
    """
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
    summary = json.loads((derived / "summary.json").read_text())
    captures = _captures_document(mission, robots, panoramas)
    metrics = _metrics_document(
        mission, robots, len(panoramas), decisions, summary["area_covered_m2"]
    )
    missing = {
        digest
        for p in panoramas
        for digest in (p.color_sha256, p.depth_sha256)
        if not service.blobs.exists(digest)
    }
    problems = _problems(robots, panoramas, summary.get("problems", []), missing)
    options = options_document(planner_options(mission.parameters, mission.planner))
    readme = archive_readme(
        {k: getattr(mission, k) for k in ("id", "name", "world", "planner", "status")}
        | {"termination": mission.termination},
        [r.name for r in robots.values()],
        [(p.width, p.height, *_camera(p)) for p in panoramas],
        options,
        include,
    )
    members = _members(service.blobs, derived, robots, panoramas, captures, metrics, missing)
    extras = [_extra(service, mission_id, panoramas, kind) for kind in include]
    return zip_stream(
        [Member("README.md", lambda: [readme.encode()]), *members, *extras],
        lambda checksums: _manifest(mission, robots, voxel_m, checksums, problems, options),
    )


def exports_dir(service, mission_id: int, panoramas) -> Path:
    """Where a mission's MCAP and E57 are cached: named, like derived_dir, by its panorama
    count and last panorama, so a cached file is never stale."""
    return service.settings.data_dir / "exports" / derived_dir(service, mission_id, panoramas).name


def export_path(service, mission_id: int, kind: str) -> Path:
    """A stored mission's `kind` export ("mcap", "e57"), built once; LookupError if missing."""
    from server.missions.formats.source import from_service

    with service.sessions() as session:
        if crud.get_mission(session, mission_id=mission_id) is None:
            raise LookupError(f"no mission {mission_id}")
        panoramas = stored_panoramas(session, mission_id)
    folder = exports_dir(service, mission_id, panoramas)
    return cached_format(folder, kind, lambda: from_service(service, mission_id))


def _extra(service, mission_id: int, panoramas, kind: str) -> Member:
    """An export as a stored member (MCAP is zstd-compressed already; E57 is kept as is so
    the stream stays fast)."""
    from server.missions.formats.source import from_service

    folder = exports_dir(service, mission_id, panoramas)

    def chunks():
        path = cached_format(folder, kind, lambda: from_service(service, mission_id))
        return read_chunks(path)

    return Member(EXTRA_FILES[kind], chunks, False)


def _folder(robot, p) -> str:
    """The archive path of a panorama's files, before `_color.png`, `_depth.png`, `.json`."""
    return f"panoramas/{robot.name}/{p.index}"


def _camera(p) -> tuple[float, float]:
    """(vertical field of view in degrees, camera height in metres) of a stored panorama."""
    return float(p.meta.get("vertical_fov_deg", 45.0)), float(p.meta.get("camera_height_m", 0.5))


def _digest(p, which: str) -> str:
    return p.color_sha256 if which == "color" else p.depth_sha256


def _problems(robots: dict, panoramas, undecodable: list[dict], missing: set[str]) -> list:
    """manifest.json's `problems`: every stored image the archive could not use, and why.

    An image that cannot be decoded is still in the archive, byte for byte as it was
    received (its checksum is in `files`), but its panorama is not in pointcloud.ply; a
    missing image is left out.
    """
    by_id = {p.id: p for p in panoramas}
    out = []
    for problem in undecodable:
        p = by_id.get(problem["panorama"])
        if p is None or _digest(p, problem["image"]) in missing:
            continue  # a missing file is reported below
        out.append(
            {
                "file": f"{_folder(robots[p.robot_id], p)}_{problem['image']}.png",
                "reason": f"{problem['reason']}; left out of pointcloud.ply",
            }
        )
    for p in panoramas:
        for which in ("color", "depth"):
            if _digest(p, which) in missing:
                out.append(
                    {
                        "file": f"{_folder(robots[p.robot_id], p)}_{which}.png",
                        "reason": "missing from the blob store; left out of the archive "
                        "and of pointcloud.ply",
                    }
                )
    return out


def _captures_document(mission, robots: dict, panoramas) -> dict:
    """captures.json, in SPEC 2.4's schema exactly: a capture names its robot by index (the
    manifest's `parameters.robots` gives each index its name)."""
    return {
        "world": mission.world,
        "planner": mission.planner,
        "seed": mission.seed,
        "start": [[r.start_x, r.start_y] for r in robots.values()],
        "captures": [
            {
                "robot": robots[p.robot_id].index,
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


def _members(blobs, derived: Path, robots: dict, panoramas, captures, metrics, missing=()):
    """The archive's members in order (FIXED_MEMBERS and MEMBERS_PER_PANORAMA count them);
    images whose digest is in `missing` are left out."""
    yield Member("captures.json", lambda: [_json(captures)])
    yield Member("metrics.json", lambda: [_json(metrics)])
    for name in ("map.yaml", "map.pgm", "layers.npy"):
        yield Member(f"map/{name}", lambda name=name: read_chunks(derived / name))
    for p in panoramas:
        robot = robots[p.robot_id]
        folder = _folder(robot, p)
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
            **panorama_documents(p.x, p.y, p.yaw, p.width, p.height, *_camera(p)),
        }
        for which in ("color", "depth"):
            if (digest := _digest(p, which)) not in missing:
                yield Member(f"{folder}_{which}.png", lambda d=digest: [blobs.get(d)], False)
        yield Member(f"{folder}.json", lambda meta=meta: [_json(meta)])
    yield Member("pointcloud.ply", lambda: read_chunks(derived / "pointcloud.ply"), False)


def _manifest(
    mission, robots: dict, voxel_m: float, checksums: dict, problems=(), options=None
) -> dict:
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
                {"index": r.index, "name": r.name, "kind": r.kind, "start": [r.start_x, r.start_y]}
                for r in robots.values()
            ],
            "voxel_m": voxel_m,
            **mission.parameters,
            # Every option with the planner's defaults filled in (older missions stored none).
            "planner_options": options
            or options_document(planner_options(mission.parameters, mission.planner)),
        },
        "files": checksums,
        "problems": list(problems),
    }


def read_chunks(path: Path, size: int = 1 << 20) -> Iterator[bytes]:
    with open(path, "rb") as f:
        while chunk := f.read(size):
            yield chunk


def derived_dir(service, mission_id: int, panoramas) -> Path:
    last = panoramas[-1].id if panoramas else 0
    return service.settings.data_dir / "derived" / f"mission-{mission_id}-{len(panoramas)}-{last}"


ABANDONED_BUILD_AGE_S = 3600.0
"""A build folder untouched this long is one a killed process left (a build writes its files
within minutes; `vantage export` may be building beside the server, so younger ones stay)."""


def remove_abandoned_builds(data_dir: Path, min_age_s: float = ABANDONED_BUILD_AGE_S) -> int:
    """Delete the temporary folders a process killed mid-build left: derived/.mission-* (an
    archive's map and point cloud) and exports/*/.mcap-* or .e57-*; how many were removed.
    A finished build is renamed out of its temporary name, so these are never read."""
    import time

    now = time.time()
    removed = 0
    for tmp in [*data_dir.glob("derived/.*"), *data_dir.glob("exports/*/.*")]:
        if not tmp.is_dir():
            continue
        try:
            touched = max([tmp.stat().st_mtime, *(f.stat().st_mtime for f in tmp.iterdir())])
        except OSError:  # removed meanwhile
            continue
        if now - touched >= min_age_s:
            shutil.rmtree(tmp, ignore_errors=True)
            removed += 1
    return removed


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
    geometry = service.catalog.info(mission.world).geometry  # no need to load the world
    grid = replayed_grid(geometry, grid_layers(mission.planner), panoramas)
    states = grid.collapsed()
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    write_map(tmp / "map.yaml", states, geometry)
    np.save(tmp / "layers.npy", grid.log_odds)
    cloud, problems = build_cloud(service.blobs, panoramas, voxel_m)
    with open(tmp / "pointcloud.ply", "wb") as f:
        for chunk in cloud.ply_chunks():
            f.write(chunk)
    area = float((states == FREE).sum()) * geometry.resolution_m**2
    summary = {
        "area_covered_m2": round(area, 2),
        "points": len(cloud),
        "voxel_m": voxel_m,
        "problems": problems,
    }
    (tmp / "summary.json").write_text(json.dumps(summary))
    try:
        tmp.rename(folder)
    except OSError:  # built concurrently by another request: keep theirs
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def build_cloud(blobs, panoramas, voxel_m: float, batch: int = 10):
    """(voxel cloud of every usable panorama, problems); merged `batch` panoramas at a time
    (fewer sorts), so memory is the cloud plus one batch of points.

    A panorama whose colour or depth PNG cannot be read or decoded is left out of the cloud,
    and each such image is reported as {"panorama": id, "image": "color"|"depth", "reason"}:
    one bad file must not make the mission's archive unbuildable.
    """
    cloud = VoxelCloud(voxel_m)
    points, colors, problems = [], [], []
    for k, p in enumerate(panoramas, start=1):
        images, bad = _decoded_images(blobs, p)
        problems += bad
        for problem in bad:
            log.warning("panorama %s: %s image left out of the cloud: %s", *problem.values())
        if images is not None:
            stride = pixel_stride(p.width, voxel_m, p.z_max_m)
            fov, height = p.meta.get("vertical_fov_deg", 45.0), p.meta.get("camera_height_m", 0.5)
            pts, cols = back_project(*images, p.x, p.y, p.yaw, fov, height, stride)
            points.append(pts)
            colors.append(cols)
        if points and (k % batch == 0 or k == len(panoramas)):
            cloud.add(np.concatenate(points), np.concatenate(colors))
            points, colors = [], []
    return cloud, problems


def _decoded_images(blobs, p) -> tuple[tuple[np.ndarray, np.ndarray] | None, list[dict]]:
    """((colour uint8 (H, W, 3), depth float32 (H, W) metres) or None, the problems of the
    images that cannot be used: [{"panorama", "image", "reason"}])."""
    decoded, problems = [], []
    for which, decode, shape in (
        ("color", decode_rgb_png, (p.height, p.width, 3)),
        ("depth", decode_depth_png, (p.height, p.width)),
    ):
        try:
            image = decode(blobs.get(_digest(p, which)))
            reason = None if image.shape == shape else f"decoded as {image.shape}, not {shape}"
        except Exception as exc:  # any failure of a stored file is that file's problem only
            reason = _reason(exc)
        if reason is None:
            decoded.append(image)
        else:
            problems.append({"panorama": p.id, "image": which, "reason": reason})
    return (None if problems else (decoded[0], decoded[1])), problems


def _reason(exc: Exception) -> str:
    if isinstance(exc, FileNotFoundError):
        return "missing from the blob store"
    detail = without_addresses(str(exc))
    text = f"cannot decode: {type(exc).__name__}: {detail}"
    return text if len(text) <= 200 else text[:197] + "..."
