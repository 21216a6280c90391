"""One mission as a plain record, read from the server's storage or a `vantage explore` folder.

The exporters only read a `MissionRecord`, so a server mission and a headless run export the
same way. Times are the mission's simulated seconds (the panoramas' `t`, SPEC 2.4).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from server.explore.registry import grid_layers
from server.missions.parameters import options_document, planner_options
from server.missions.replay import replay, stored_panoramas
from server.robots.stitch import DEFAULT_VERTICAL_FOV_DEG, decode_depth_png
from server.storage import crud
from server.storage.pointcloud import VoxelCloud, back_project, decode_rgb_png, pixel_stride
from server.worlds.errors import without_addresses

log = logging.getLogger("vantage.formats")
DEFAULT_CAMERA_HEIGHT_M = 0.5


class SourceError(ValueError):
    """A folder or mission that cannot be exported; the message names the problem."""


@dataclass(frozen=True)
class RobotRecord:
    name: str
    index: int
    start_xy: tuple[float, float]


@dataclass(frozen=True)
class PanoramaRecord:
    """One panorama: its pose (map frame, metres, radians), time, camera and images."""

    robot: str
    robot_index: int
    index: int
    x: float
    y: float
    yaw: float
    t: float
    width: int
    height: int
    vertical_fov_deg: float
    camera_height_m: float
    z_max_m: float
    angles_rad: np.ndarray | None
    """(K,) the planning scan's beam directions in the map frame; None when not stored."""
    ranges_m: np.ndarray | None
    color_png: Callable[[], bytes] | None = field(repr=False, default=None)
    depth_png: Callable[[], bytes] | None = field(repr=False, default=None)

    def images(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(colour uint8 (H, W, 3), depth float32 (H, W) metres), or None (logged) when an
        image is missing or cannot be decoded: one bad file does not stop an export."""
        if self.color_png is None or self.depth_png is None:
            return None
        try:
            color = decode_rgb_png(self.color_png())
            depth = decode_depth_png(self.depth_png())
        except Exception as exc:  # a stored file's failure is that panorama's only
            why = without_addresses(str(exc))
            log.warning("panorama %s/%s: images left out: %s", self.robot, self.index, why)
            return None
        if color.shape[:2] != (self.height, self.width) or depth.shape != color.shape[:2]:
            log.warning("panorama %s/%s: images are not %dx%d", self.robot, self.index,
                        self.width, self.height)  # fmt: skip
            return None
        return color, depth


@dataclass(frozen=True)
class GoalRecord:
    """A planner decision: the goal it chose (None when it stopped) and its top candidates."""

    robot: str
    t: float
    goal_xy: tuple[float, float] | None
    reward: float | None
    candidates: tuple[dict, ...]
    """{"x", "y", "reward", "cost", "ratio"} each, best first."""


@dataclass(frozen=True)
class MissionRecord:
    name: str
    world: str
    planner: str
    seed: int | None
    termination: str | None
    robots: tuple[RobotRecord, ...]
    panoramas: tuple[PanoramaRecord, ...]
    goals: tuple[GoalRecord, ...]
    geometry: object
    """GridGeometry of the explored map."""
    planner_options: dict
    maps: Callable[[], Iterator[tuple[float, np.ndarray]]] = field(repr=False)
    """(t, states int8 (rows, cols) FREE 0 / OCCUPIED 1 / UNKNOWN -1) after each panorama,
    or once (the final map) when the panoramas' scans are not stored."""


def panorama_cloud(p: PanoramaRecord, voxel_m: float):
    """(points float32 (n, 3) map frame, colours uint8 (n, 3)) of one panorama, thinned to
    its first point per voxel_m voxel as the archive's pointcloud.ply is; None if the
    images cannot be used."""
    images = p.images()
    if images is None:
        return None
    stride = pixel_stride(p.width, voxel_m, p.z_max_m)
    points, colors = back_project(
        *images, p.x, p.y, p.yaw, p.vertical_fov_deg, p.camera_height_m, stride
    )
    cloud = VoxelCloud(voxel_m)
    cloud.add(points, colors)
    return cloud.points, cloud.colors


def _goal_times(goals_by_robot: dict[str, list], capture_times: dict[str, list[float]]):
    """A robot's k-th decision is made when its (k-1)-th panorama is in (the first at 0 s)."""
    for robot, decisions in goals_by_robot.items():
        times = [0.0, *capture_times.get(robot, [])]
        for k, decision in enumerate(decisions):
            yield robot, times[min(k, len(times) - 1)], decision


def from_service(service, mission_id: int) -> MissionRecord:
    """A stored mission; LookupError when there is none."""
    with service.sessions() as session:
        mission = crud.get_mission(session, mission_id=mission_id)
        if mission is None:
            raise LookupError(f"no mission {mission_id}")
        robots = {r.id: r for r in mission.robots}
        stored = stored_panoramas(session, mission_id)
        decisions = [(robots[d.robot_id].name, d.record) for d in
                     crud.list_decisions(session, mission_id=mission_id)]  # fmt: skip
        session.expunge_all()
    geometry = service.catalog.info(mission.world).geometry
    blobs = service.blobs
    panoramas = tuple(
        PanoramaRecord(
            robots[p.robot_id].name,
            robots[p.robot_id].index,
            p.index,
            p.x,
            p.y,
            p.yaw,
            p.t,
            p.width,
            p.height,
            float(p.meta.get("vertical_fov_deg", DEFAULT_VERTICAL_FOV_DEG)),
            float(p.meta.get("camera_height_m", DEFAULT_CAMERA_HEIGHT_M)),
            p.z_max_m,
            p.angles,
            p.ranges,
            lambda d=p.color_sha256: blobs.get(d),
            lambda d=p.depth_sha256: blobs.get(d),
        )
        for p in stored
    )
    by_robot: dict[str, list] = {}
    for name, record in decisions:
        by_robot.setdefault(name, []).append(record)
    goals = _goals(by_robot, panoramas)
    layers = grid_layers(mission.planner)

    def maps() -> Iterator[tuple[float, np.ndarray]]:
        from server.explore.grid import AngleGrid

        grid = AngleGrid(geometry, layers)
        for p, _ in zip(stored, replay(grid, stored), strict=True):
            yield p.t, grid.collapsed()

    return MissionRecord(
        mission.name,
        mission.world,
        mission.planner,
        mission.seed,
        mission.termination,
        tuple(RobotRecord(r.name, r.index, (r.start_x, r.start_y)) for r in robots.values()),
        panoramas,
        goals,
        geometry,
        options_document(planner_options(mission.parameters, mission.planner)),
        maps,
    )


def _goals(by_robot: dict[str, list], panoramas) -> tuple[GoalRecord, ...]:
    times: dict[str, list[float]] = {}
    for p in panoramas:
        times.setdefault(p.robot, []).append(p.t)
    out = []
    for robot, t, record in _goal_times(by_robot, times):
        goal = record.get("goal")
        out.append(
            GoalRecord(
                robot,
                t,
                None if goal is None else (float(goal[0]), float(goal[1])),
                record.get("reward"),
                tuple(record.get("candidates", ())),
            )
        )
    return tuple(sorted(out, key=lambda g: g.t))


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise SourceError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SourceError(f"{path} is not valid JSON: {exc}") from exc


def from_folder(folder: Path) -> MissionRecord:
    """A `vantage explore --out DIR` folder (SPEC 2.4): captures.json, map.yaml and, unless
    it ran with --no-images, panoramas/<robot>/<index>_color.png, _depth.png, .json.

    A run folder stores no scans or decision records: its LaserScans are the depth
    panoramas' horizon rows, its map is the final explored map, and it has no goals."""
    from server.worlds.rosmap import MapError, load_map

    captures_path = folder / "captures.json"
    if not captures_path.is_file():
        raise SourceError(f"{folder} has no captures.json: not a `vantage explore` folder")
    doc = _read_json(captures_path)
    _check_captures(doc, captures_path)
    try:
        explored = load_map(folder / "map.yaml")
    except MapError as exc:
        raise SourceError(str(exc)) from exc
    starts = [tuple(map(float, s)) for s in doc.get("start", [])]
    robots = tuple(RobotRecord(str(i), i, s) for i, s in enumerate(starts))
    options = planner_options(None, doc.get("planner", "angle"))
    panoramas = []
    for c in doc.get("captures", []):
        panoramas.append(_folder_panorama(folder, c, options.model.z_max_m))
    last_t = max((p.t for p in panoramas), default=0.0)
    states = explored.states

    def maps() -> Iterator[tuple[float, np.ndarray]]:
        yield last_t, states

    return MissionRecord(
        folder.name,
        str(doc.get("world", "")),
        str(doc.get("planner", "")),
        doc.get("seed"),
        doc.get("termination"),
        robots,
        tuple(panoramas),
        (),
        explored.geometry,
        options_document(options),
        maps,
    )


def _check_captures(doc, path: Path) -> None:
    """SPEC 2.4's schema, as far as an export reads it: SourceError naming the first fault.
    The positions are checked as `vantage evaluate` checks them (capture_points)."""
    from server.evaluation.report import capture_points, finite_value

    if not isinstance(doc, dict) or not isinstance(doc.get("captures"), list):
        raise SourceError(f"{path}: not a captures document (an object with a 'captures' list)")
    try:
        for s in doc.get("start", []):
            if not isinstance(s, list) or len(s) != 2:
                raise ValueError("'start' must be a list of [x, y] pairs of finite numbers")
            for v in s:
                finite_value(v, "a 'start' coordinate")
        capture_points(doc)  # each an object with finite x and y
        for k, c in enumerate(doc["captures"]):
            for key in ("robot", "index", "yaw", "t"):
                if key not in c:
                    raise ValueError(f"capture {k} has no '{key}'")
            for key in ("robot", "index"):
                if isinstance(c[key], bool) or not isinstance(c[key], int) or c[key] < 0:
                    raise ValueError(f"capture {k} '{key}' must be a whole number >= 0")
            for key in ("yaw", "t"):
                finite_value(c[key], f"capture {k} '{key}'")
    except (TypeError, ValueError) as exc:
        raise SourceError(f"{path}: {exc}") from None


def _folder_panorama(folder: Path, c: dict, z_max_m: float) -> PanoramaRecord:
    base = folder / "panoramas" / str(c["robot"]) / str(c["index"])
    meta = _read_json(base.with_suffix(".json")) if base.with_suffix(".json").is_file() else {}
    color = base.with_name(f"{base.name}_color.png")
    depth = base.with_name(f"{base.name}_depth.png")
    found = {name: path.is_file() for name, path in (("colour", color), ("depth", depth))}
    has_images = bool(meta) and all(found.values())
    if any(found.values()) and not has_images:  # a folder made --no-images has neither
        missing = [name for name, there in found.items() if not there] or ["its .json"]
        log.warning(
            "panorama %s/%s: left out of the export: no %s", c["robot"], c["index"], missing[0]
        )
    p = PanoramaRecord(
        str(c["robot"]),
        int(c["robot"]),
        int(c["index"]),
        float(c["x"]),
        float(c["y"]),
        float(c["yaw"]),
        float(c["t"]),
        int(meta.get("width", 0)),
        int(meta.get("height", 0)),
        float(meta.get("vertical_fov_deg", DEFAULT_VERTICAL_FOV_DEG)),
        float(meta.get("camera_height_m", DEFAULT_CAMERA_HEIGHT_M)),
        z_max_m,
        None,
        None,
        color.read_bytes if has_images else None,
        depth.read_bytes if has_images else None,
    )
    return p


def horizon_scan(p: PanoramaRecord):
    """(angles_rad (W,), ranges_m (W,)) of the depth panorama's two horizon rows (elevation
    0 lies between them), one beam per column (evenly spaced, as a LaserScan's are), for a
    panorama whose planning scan was not stored; +inf where there is no return, as the
    stored planning scans have it and REP 117 asks of a LaserScan (a 0 above range_min
    would read as a hit at the sensor). None without images."""
    if p.depth_png is None:
        return None
    try:
        depth = decode_depth_png(p.depth_png())
    except Exception as exc:
        log.warning("panorama %s/%s: no scan: %s", p.robot, p.index, without_addresses(str(exc)))
        return None
    h, w = depth.shape
    rows = depth[h // 2 - 1 : h // 2 + 1] if h >= 2 else depth
    tan_el = math.tan(math.radians(p.vertical_fov_deg) / 2) / h  # half a row off the horizon
    horizontal = rows.max(axis=0) / math.sqrt(1 + tan_el**2)
    horizontal = np.where(horizontal > 0, horizontal, np.inf)  # depth 0: no return
    angles = p.yaw + math.pi - 2 * math.pi * (np.arange(w) + 0.5) / w
    return angles, horizontal.astype(np.float64)
