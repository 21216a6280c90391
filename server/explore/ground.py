"""Where a robot can go and which goals are taken: the traversable ground and path costs
from the robot, paths to goals, the open frontiers, and the candidates excluded near other
robots' goals and the team's earlier panoramas."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from server.explore.decision import PlannerOptions, PlanRequest
from server.explore.frontier import FrontierGoal, choose_frontier_goal, frontier_groups
from server.explore.grid import AngleGrid
from server.explore.planning import (
    astar_path,
    nearest_traversable,
    path_costs,
    traversable_mask,
)


@dataclass(frozen=True)
class Ground:
    """Where the robot can go: traversable mask, its start cell and path costs."""

    collapsed: np.ndarray
    traversable: np.ndarray
    start: tuple[int, int] | None
    costs: np.ndarray


def robot_ground(grid: AngleGrid, robot_xy, options: PlannerOptions) -> Ground:
    g = grid.geometry
    radius_cells = round(options.robot_radius_m / g.resolution_m, 6)
    collapsed = grid.collapsed()
    traversable = traversable_mask(collapsed, radius_cells)
    row, col = g.cell_of_point(*robot_xy)
    start: tuple[int, int] | None = (row, col)
    if not (g.contains(row, col) and traversable[row, col]):
        start = nearest_traversable(traversable, (row, col), options.start_snap_m / g.resolution_m)
    if start is None:
        return Ground(collapsed, traversable, None, np.full(g.shape, np.inf))
    return Ground(collapsed, traversable, start, path_costs(traversable, start, g.resolution_m))


def open_frontiers(grid: AngleGrid, ground: Ground, request: PlanRequest, o: PlannerOptions):
    """Reachable frontier goals, with the group sizes, not excluded (see excluded_mask)."""
    groups = frontier_groups(ground.collapsed, o.frontier_min_size)
    radius = o.snap_radius_m / grid.geometry.resolution_m
    goals = choose_frontier_goal(groups, ground.traversable, ground.costs, radius)
    goals = _away_from_captures(goals, groups, grid.geometry, ground, request, o)
    cells = np.array([goal.goal_cell for goal in goals], dtype=np.int64).reshape(-1, 2)
    x, y = grid.geometry.world_from_cell(cells[:, 0], cells[:, 1])
    # A frontier still there after a panorama at its goal cannot be seen from there.
    taken = excluded_mask(x, y, request, o)
    return [
        (goal, float(x[i]), float(y[i]), groups[goal.group_index].size, bool(taken[i]))
        for i, goal in enumerate(goals)
    ]


def _away_from_captures(goals, groups, g, ground: Ground, request: PlanRequest, o):
    """The goals, each moved off the earlier panoramas where one lies within capture_spacing
    of them: to the reachable cell nearest the group's centroid, within the snap radius, that
    no panorama lies that close to (the goal stays, and so is taken, when there is none). A
    group seen down a narrow gap, or in two parts, has its centroid beside a pose that saw
    it; from there it cannot be seen further, and the rest of the group would be given up."""
    captures = np.asarray(request.captures, dtype=np.float64).reshape(-1, 2)
    if len(goals) == 0 or len(captures) == 0:
        return goals
    cells = np.array([goal.goal_cell for goal in goals], dtype=np.int64)
    x, y = g.world_from_cell(cells[:, 0], cells[:, 1])
    near = np.zeros(len(goals), dtype=bool)
    _mark_near(x, y, captures, o.capture_spacing_m, False, near)
    if not near.any():
        return goals
    allowed = ground.traversable & np.isfinite(ground.costs)
    radius = o.snap_radius_m / g.resolution_m
    spacing_cells = o.capture_spacing_m / g.resolution_m
    moved = list(goals)
    for i in np.flatnonzero(near):
        centre = groups[goals[i].group_index].centroid_rc
        free = _off_captures(allowed, centre, radius + spacing_cells + 1, captures, g, o)
        cell = nearest_traversable(free, centre, radius)
        if cell is not None:
            moved[i] = FrontierGoal(goals[i].group_index, cell, float(ground.costs[cell]))
    moved.sort(key=lambda goal: (goal.cost_m, goal.group_index))
    return moved


def _off_captures(allowed, centre, reach_cells, captures, g, o) -> np.ndarray:
    """allowed, less the cells within capture_spacing (strictly) of a capture, in the window
    of reach_cells around centre (row, col); the rest of the grid is left out."""
    rows, cols = allowed.shape
    r0, r1 = max(0, int(centre[0] - reach_cells)), min(rows, int(centre[0] + reach_cells) + 1)
    c0, c1 = max(0, int(centre[1] - reach_cells)), min(cols, int(centre[1] + reach_cells) + 1)
    out = np.zeros_like(allowed)
    if r0 >= r1 or c0 >= c1:
        return out
    rr, cc = np.mgrid[r0:r1, c0:c1]
    wx, wy = g.world_from_cell(rr, cc)
    window = allowed[r0:r1, c0:c1].copy()
    spacing_sq = o.capture_spacing_m * o.capture_spacing_m
    lo_x, lo_y = g.world_from_cell(r0, c0)
    hi_x, hi_y = g.world_from_cell(r1 - 1, c1 - 1)
    m = o.capture_spacing_m
    inside = (captures[:, 0] > lo_x - m) & (captures[:, 0] < hi_x + m)
    inside &= (captures[:, 1] > lo_y - m) & (captures[:, 1] < hi_y + m)
    for cx, cy in captures[inside]:
        window &= (wx - cx) ** 2 + (wy - cy) ** 2 >= spacing_sq
    out[r0:r1, c0:c1] = window
    return out


def excluded_mask(
    x: np.ndarray, y: np.ndarray, request: PlanRequest, o: PlannerOptions
) -> np.ndarray:
    """bool (n,): candidates near another robot's goal or an earlier panorama."""
    goals = np.asarray(request.other_goals, dtype=np.float64).reshape(-1, 2)
    captures = np.asarray(request.captures, dtype=np.float64).reshape(-1, 2)
    excluded = np.zeros(len(x), dtype=bool)
    _mark_near(x, y, goals, o.exclusion_radius_m, True, excluded)
    _mark_near(x, y, captures, o.capture_spacing_m, False, excluded)
    return excluded


@njit(cache=True, nogil=True)
def _mark_near(x, y, points, radius, inclusive, out):
    """out[i] |= point i lies within radius of one of points (or at it, when inclusive)."""
    r2 = radius * radius
    for i in range(x.shape[0]):
        if out[i]:
            continue
        for k in range(points.shape[0]):
            d2 = (x[i] - points[k, 0]) ** 2 + (y[i] - points[k, 1]) ** 2
            if d2 < r2 or (inclusive and d2 == r2):
                out[i] = True
                break


def near_any(x: np.ndarray, y: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """bool (n,): np.hypot(x - px, y - py) <= radius for some point (k, 2), exactly as
    that test reads, but evaluated only on the pairs a box around each point lets through."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    near = np.zeros(len(x), dtype=bool)
    if len(points) == 0 or len(x) == 0:
        return near
    # hypot is at least the larger leg, so the box (with a margin for rounding) loses none.
    i, k = _pairs_in_box(x, y, points, radius * (1.0 + 1e-9))
    hit = np.hypot(x[i] - points[k, 0], y[i] - points[k, 1]) <= radius
    near[i[hit]] = True
    return near


@njit(cache=True, nogil=True)
def _pairs_in_box(x, y, points, half):
    """(i, k) of every x[i], y[i] within half of points[k] in both x and y."""
    count = 0
    for i in range(x.shape[0]):
        for k in range(points.shape[0]):
            if abs(x[i] - points[k, 0]) <= half and abs(y[i] - points[k, 1]) <= half:
                count += 1
    pi = np.empty(count, dtype=np.int64)
    pk = np.empty(count, dtype=np.int64)
    j = 0
    for i in range(x.shape[0]):
        for k in range(points.shape[0]):
            if abs(x[i] - points[k, 0]) <= half and abs(y[i] - points[k, 1]) <= half:
                pi[j] = i
                pk[j] = k
                j += 1
    return pi, pk


def path_xy(grid: AngleGrid, ground: Ground, goal: tuple[int, int]) -> np.ndarray:
    cells = astar_path(ground.traversable, ground.start, goal, grid.geometry.resolution_m)
    x, y = grid.geometry.world_from_cell(cells[:, 0], cells[:, 1])
    return np.stack([x, y], axis=1)
