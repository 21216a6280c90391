"""The scene's layers as plain arrays (map frame, metres, z up): no viser, no database.

Each builder returns what one batched scene node needs, so the scene stays a handful of
nodes whatever the mission's size: one image per ground layer, one line-segment node for
every angle mark, one batched mesh per kind of marker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw

from server.explore.geometry import OCCUPIED, GridGeometry
from server.explore.grid import AngleGrid
from server.missions.quality_map import seen_sides

ROBOT_COLORS = np.array(
    [(230, 80, 60), (50, 130, 230), (60, 180, 90), (240, 170, 30), (160, 90, 210),
     (30, 190, 190), (220, 90, 170), (130, 130, 60)],
    dtype=np.uint8,
)  # fmt: skip
DIRECTION_COLORS = np.array(
    [(230, 60, 50), (60, 190, 70), (50, 110, 235), (245, 200, 30)], dtype=np.uint8
)
"""Seen from the east, north, west, south (the angle layers' order, SPEC 1.1)."""
MARK_CELL_PX = 4
"""Pixels per cell edge of the angle-mark overlay (fewer on maps over 1024 cells)."""
MARKS_MAX_SIDE_PX = 4096
PATH_WIDTH_PX = 3


def robot_color(index: int) -> np.ndarray:
    return ROBOT_COLORS[index % len(ROBOT_COLORS)]


def map_center(geometry: GridGeometry) -> tuple[float, float]:
    g = geometry
    return (g.origin_x_m + g.cols * g.resolution_m / 2, g.origin_y_m + g.rows * g.resolution_m / 2)


def marks_pixels_per_cell(geometry: GridGeometry, max_side_px: int = MARKS_MAX_SIDE_PX) -> int:
    return int(np.clip(max_side_px // max(geometry.rows, geometry.cols), 2, MARK_CELL_PX))


def angle_marks_rgba(grid: AngleGrid, k: int | None = None) -> np.ndarray:
    """uint8 (rows k, cols k, 4) overlay, row 0 at the top, each cell k x k pixels: for each
    side an occupied cell has been seen from, the cell in front of that face (where the view
    came from) is painted whole in the side's colour; transparent elsewhere.

    A whole cell per seen face, not a one-pixel edge: at the default zoom a cell is two or
    three screen pixels, and an edge line's colour could not be told apart (issue 12). A
    wall seen from both sides shows two colours, one on each side of the dark wall.
    One image instead of a line per mark: a textured quad costs the browser the same for
    ten or ten thousand walls.
    """
    k = k or marks_pixels_per_cell(grid.geometry)
    seen = seen_sides(grid)
    occupied = grid.collapsed() == OCCUPIED
    rows, cols = grid.geometry.shape
    cells = np.zeros((rows, cols, 4), dtype=np.uint8)
    # The neighbour a side looks out of: east (0, +1), north (+1, 0), west (0, -1), south.
    offsets = {0: (0, 1), 1: (1, 0), 2: (0, -1), 3: (-1, 0)}
    for side, (dr, dc) in offsets.items():
        r, c = np.nonzero(seen[side])
        r, c = r + dr, c + dc
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        r, c = r[inside], c[inside]
        front = ~occupied[r, c]
        cells[r[front], c[front], :3] = DIRECTION_COLORS[side]
        cells[r[front], c[front], 3] = 255
    out = np.repeat(np.repeat(cells, k, axis=0), k, axis=1)
    return np.ascontiguousarray(out[::-1])


def quality_rgba(cell_px: np.ndarray, threshold_px: float, k: int) -> np.ndarray:
    """uint8 (rows k, cols k, 4) overlay, row 0 at the top: every known wall cell of a
    quality map (cell_px NaN elsewhere) grey unseen, red under threshold_px, green over."""
    from server.missions.quality_map import GOOD_RGB, LOW_RGB, UNSEEN_RGB

    wall = ~np.isnan(cell_px)
    px = np.where(wall, cell_px, 0.0)
    cells = np.zeros((*cell_px.shape, 4), dtype=np.uint8)
    for mask, rgb in (
        (wall & (px == 0), UNSEEN_RGB),
        (wall & (px > 0) & (px < threshold_px), LOW_RGB),
        (wall & (px >= threshold_px), GOOD_RGB),
    ):
        cells[mask, :3] = rgb
        cells[mask, 3] = 255
    out = np.repeat(np.repeat(cells, k, axis=0), k, axis=1)
    return np.ascontiguousarray(out[::-1])


@dataclass(frozen=True)
class CandidateMarks:
    """The latest decision's candidates of every robot, ready for one batched mesh each."""

    positions: np.ndarray  # float32 (n, 3)
    colors: np.ndarray  # uint8 (n, 3)
    scales: np.ndarray  # float32 (n,)
    info: tuple[dict, ...]  # per instance: robot, reward, cost, ratio, status


CANDIDATE_STYLE = {
    "chosen": ((255, 255, 255), 2.2),
    "held": ((20, 20, 20), 1.4),
    "near panorama": ((140, 140, 140), 1.0),
    "candidate": ((255, 215, 90), 1.0),
}
"""Colour and size of each candidate status; a chosen goal is also ringed in robot colour."""


def candidate_status(candidate: dict, goal, other_goals, exclusion_radius_m: float) -> str:
    """chosen, held (another robot's goal is within the radius), near panorama, candidate."""
    x, y = candidate["x"], candidate["y"]
    if goal is not None and math.hypot(x - goal[0], y - goal[1]) < 1e-3:  # records round
        return "chosen"
    if not candidate.get("excluded"):
        return "candidate"
    if any(math.hypot(x - gx, y - gy) <= exclusion_radius_m + 1e-9 for gx, gy in other_goals):
        return "held"
    return "near panorama"


def candidate_marks(decisions: list[dict], exclusion_radius_m: float) -> CandidateMarks:
    """decisions: records in order, each with "robot" (name), "goal", "candidates".

    For each robot its latest decision is shown; a candidate it excluded counts as held by
    another robot when that robot's goal, as of its own latest earlier decision, is near.
    """
    latest: dict[str, int] = {}
    for i, d in enumerate(decisions):
        latest[d["robot"]] = i
    positions, colors, scales, info = [], [], [], []
    for robot, i in sorted(latest.items(), key=lambda kv: kv[1]):
        d = decisions[i]
        others = {}
        for earlier in decisions[:i]:
            if earlier["robot"] != robot:
                others[earlier["robot"]] = earlier.get("goal")
        other_goals = [g for g in others.values() if g is not None]
        for c in d.get("candidates", ()):
            status = candidate_status(c, d.get("goal"), other_goals, exclusion_radius_m)
            color, scale = CANDIDATE_STYLE[status]
            positions.append((c["x"], c["y"], 0.0))
            colors.append(color)
            scales.append(scale)
            units = {"planner": d.get("planner"), "cost_unit": d.get("cost_unit", "m")}
            info.append({"robot": robot, "decision": d.get("id"), "status": status, **units, **c})
    return CandidateMarks(
        np.asarray(positions, dtype=np.float32).reshape(-1, 3),
        np.asarray(colors, dtype=np.uint8).reshape(-1, 3),
        np.asarray(scales, dtype=np.float32),
        tuple(info),
    )


def corners(path_xy: np.ndarray) -> np.ndarray:
    """The polyline's ends and the points where its direction changes: a grid path's
    straight runs of cell steps become single segments."""
    if len(path_xy) < 3:
        return path_xy
    step = np.diff(path_xy, axis=0)
    turn = np.abs(step[1:, 0] * step[:-1, 1] - step[1:, 1] * step[:-1, 0]) > 1e-9
    turn |= np.einsum("ij,ij->i", step[1:], step[:-1]) <= 0
    return path_xy[np.concatenate([[True], turn, [True]])]


def robot_paths(decisions: list[dict], robot_index: dict[str, int]):
    """Planned paths of every decision as segments (n, 2, 3) and robot colours (n, 2, 3)."""
    segments, colors = [], []
    for d in decisions:
        path = corners(np.asarray(d.get("path") or [], dtype=np.float32).reshape(-1, 2))
        if len(path) < 2:
            continue
        seg = np.zeros((len(path) - 1, 2, 3), dtype=np.float32)
        seg[:, 0, :2], seg[:, 1, :2] = path[:-1], path[1:]
        seg[:, :, 2] = 0.02
        segments.append(seg)
        color = robot_color(robot_index.get(d["robot"], 0))
        colors.append(np.broadcast_to(color, seg.shape).copy())
    if not segments:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    return np.concatenate(segments), np.concatenate(colors)


def paths_rgba(decisions: list[dict], robot_index: dict[str, int], geometry, k: int) -> np.ndarray:
    """uint8 (rows k, cols k, 4) overlay of every planned path, PATH_WIDTH_PX wide in its
    robot's colour, row 0 at the top; a textured quad is far cheaper for a browser to draw
    than thousands of line segments (1,462 segments of office's 150 panoramas took a
    software renderer 40 ms a frame)."""
    g = geometry
    image = Image.new("RGBA", (g.cols * k, g.rows * k), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    segments, colors = robot_paths(decisions, robot_index)
    # PIL puts pixel i's centre at i; in the map frame it is at i + 0.5.
    px = (segments[:, :, 0] - g.origin_x_m) / g.resolution_m * k - 0.5
    py = g.rows * k - (segments[:, :, 1] - g.origin_y_m) / g.resolution_m * k - 0.5
    for (x0, x1), (y0, y1), color in zip(px, py, colors[:, 0], strict=True):
        draw.line([(x0, y0), (x1, y1)], fill=(*map(int, color), 255), width=PATH_WIDTH_PX)
    return np.asarray(image)


def yaw_wxyz(yaw_rad: np.ndarray) -> np.ndarray:
    """float32 (n, 4) quaternions (w, x, y, z) of rotations about +z."""
    yaw = np.asarray(yaw_rad, dtype=float).reshape(-1)
    out = np.zeros((len(yaw), 4), dtype=np.float32)
    out[:, 0], out[:, 3] = np.cos(yaw / 2), np.sin(yaw / 2)
    return out


def cylinder_mesh(radius_m: float, height_m: float, sides: int = 12):
    """An upright cylinder on z = 0: vertices (2 sides + 2, 3), faces (4 sides, 3)."""
    a = 2 * math.pi * np.arange(sides) / sides
    ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a)], axis=1)
    bottom = np.column_stack([ring, np.zeros(sides)])
    top = np.column_stack([ring, np.full(sides, height_m)])
    vertices = np.vstack([bottom, top, [(0, 0, 0), (0, 0, height_m)]]).astype(np.float32)
    i = np.arange(sides)
    j = (i + 1) % sides
    c0, c1 = 2 * sides, 2 * sides + 1
    faces = np.vstack(
        [
            np.column_stack([i, j, sides + j]),
            np.column_stack([i, sides + j, sides + i]),
            np.column_stack([np.full(sides, c1), sides + i, sides + j]),
            np.column_stack([np.full(sides, c0), j, i]),
        ]
    )
    return vertices, faces.astype(np.uint32)


def arrow_mesh(length_m: float = 0.45, width_m: float = 0.3, height_m: float = 0.12):
    """A flat wedge pointing along +x (a robot's heading): vertices (6, 3), faces (8, 3)."""
    tip, back, side = length_m * 0.6, -length_m * 0.4, width_m / 2
    outline = np.array([(tip, 0.0), (back, side), (back, -side)])
    vertices = np.vstack(
        [np.column_stack([outline, np.zeros(3)]), np.column_stack([outline, np.full(3, height_m)])]
    ).astype(np.float32)
    faces = np.array(
        [(0, 2, 1), (3, 4, 5), (0, 1, 4), (0, 4, 3), (1, 2, 5), (1, 5, 4), (2, 0, 3), (2, 3, 5)],
        dtype=np.uint32,
    )
    return vertices, faces
