"""Where a robot can go and which goals are taken: the traversable ground and path costs
from the robot, paths to goals, the open frontiers, and the candidates excluded near other
robots' goals and the team's earlier panoramas."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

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


class MapViews:
    """What planning reads of one state of the map that is the same for every robot: the
    collapsed grid, the traversable mask at each clearance and the frontier groups, each
    built when first asked for.

    A planner keeps the last one while the collapsed grid stays the same (`of`), so the
    robots a core plans against one map build them once: after a teammate's panorama near a
    mission's end, every robot that had stopped plans again (on willow with 20 robots, up to
    19 at a time).
    """

    def __init__(self, collapsed: np.ndarray):
        self.collapsed = collapsed
        self._traversable: dict[float, np.ndarray] = {}
        self._groups: dict[int, list] = {}

    @classmethod
    def of(cls, grid: AngleGrid, last: MapViews | None = None) -> MapViews:
        """The views of the grid as it is now: `last` if its collapsed grid is the same."""
        collapsed = grid.collapsed()
        if last is not None and np.array_equal(last.collapsed, collapsed):
            return last
        return cls(collapsed)

    def traversable(self, radius_cells: float) -> np.ndarray:
        """traversable_mask at this radius. Shared: read it, never write to it."""
        if radius_cells not in self._traversable:
            self._traversable[radius_cells] = traversable_mask(self.collapsed, radius_cells)
        return self._traversable[radius_cells]

    def frontier_groups(self, min_size: int) -> list:
        if min_size not in self._groups:
            self._groups[min_size] = frontier_groups(self.collapsed, min_size)
        return self._groups[min_size]


@dataclass(frozen=True)
class Ground:
    """Where the robot can go: traversable mask, its start cell and path costs."""

    views: MapViews
    traversable: np.ndarray
    start: tuple[int, int] | None
    costs: np.ndarray
    note: str | None = None
    """Why the robot plans at half its clearance, for its decision record; None at the full
    clearance."""

    @property
    def collapsed(self) -> np.ndarray:
        return self.views.collapsed


def robot_ground(
    grid: AngleGrid, robot_xy, options: PlannerOptions, views: MapViews | None = None
) -> Ground:
    """The robot's ground at its clearance; shut in where it stands, or in a pocket, at half
    of it.

    Shut in: no cell within start_snap_m of the robot is traversable at the full clearance.
    The robot stands there, so the map is wrong about the cells round it: a speckle, or a
    cell beside it that no scan has seen (on willow one robot of five stood so for 44 % of a
    mission). It then plans from its own cell at half the clearance, for goals that are poses
    at the full clearance only; it is blocked only if half the clearance leaves it no ground.

    A pocket: the ground the robot can reach is smaller than a disc of the capture spacing,
    so it holds no pose for another panorama. The robot drove in, so the way out is there;
    the map around it filled in after it passed (a doorway's jambs, laser speckle) and
    closed it at the full clearance. The robot then plans at half its radius, for as long
    as it stands in the pocket.

    views: the map's views (MapViews.of(grid)), shared with other robots planned on it.
    """
    g = grid.geometry
    views = views or MapViews.of(grid)
    ground = _ground_at(grid, views, robot_xy, options, options.robot_radius_m)
    if ground.start is not None and not _in_pocket(ground, options, g.resolution_m):
        return ground
    wider = _ground_at(grid, views, robot_xy, options, options.robot_radius_m / 2)
    if wider.start is None:
        return ground
    if ground.start is None:
        poses = np.where(ground.traversable, wider.costs, np.inf)
        note = (
            f"shut in where it stands: no cell within {options.start_snap_m:g} m is clear at "
            f"{_clearance(options)}, so it plans at half that, for a goal clear at the full one"
        )
        return Ground(views, wider.traversable, wider.start, poses, note)
    reached = np.isfinite(ground.costs).sum()
    if np.isfinite(wider.costs).sum() <= reached:
        return ground
    note = (
        f"in a pocket of {reached * g.resolution_m**2:.1f} m2 at {_clearance(options)}, too "
        "small for another panorama, so it plans at half that"
    )
    return replace(wider, note=note)


def _clearance(o: PlannerOptions) -> str:
    return f"{o.robot_radius_m:g} m clearance"


def ground_out_of_trap(grid: AngleGrid, ground: Ground, request: PlanRequest, o: PlannerOptions):
    """The robot's ground at half its clearance, if at its full clearance the place of one
    of the team's panoramas is cut off from it and at half it is not; else None.

    Every panorama's place was reached from the robot's start, so a place cut off means the
    map closed a passage at the full clearance after a robot used it (speckle on a
    doorway's jambs). A room larger than a pocket can trap a robot that way: on willow one
    of two robots waited 45 % of the mission in 4 m2 while its teammate explored alone.
    The planner uses this ground only when it would stop on its own, and only for goals
    that are poses at the full clearance off the ground it has: the costs are infinite
    everywhere else.
    """
    g = grid.geometry
    captures = np.asarray(request.captures, dtype=np.float64).reshape(-1, 2)
    if len(captures) == 0:
        return None
    cells = np.stack(g.cell_from_world(captures[:, 0], captures[:, 1]), axis=1).astype(np.int64)
    window = math.ceil(o.start_snap_m / g.resolution_m)
    cut = _cut_off(ground.costs, cells, window)
    if not cut.any():
        return None
    wider = _ground_at(grid, ground.views, request.robot_xy, o, o.robot_radius_m / 2)
    if wider.start is None or _cut_off(wider.costs, cells[cut], window).all():
        return None
    # Goals: poses at the full clearance, off the ground the robot has (one there would
    # not get it out, and one by a wall only the half clearance allows is no better).
    outside = np.where(ground.traversable & ~np.isfinite(ground.costs), wider.costs, np.inf)
    note = (
        f"cut off at {_clearance(o)} from {int(cut.sum())} of the team's panorama places, so "
        "it plans at half that, for a goal clear at the full one beyond the ground it had"
    )
    return Ground(wider.views, wider.traversable, wider.start, outside, note)


@njit(cache=True, nogil=True)
def _cut_off(costs, cells, window):
    """bool (n,): no cell within window cells (a square) of cells[i] has a finite cost;
    a cell off the grid is cut off."""
    rows, cols = costs.shape
    out = np.ones(cells.shape[0], dtype=np.bool_)
    for i in range(cells.shape[0]):
        r, c = cells[i, 0], cells[i, 1]
        if 0 <= r < rows and 0 <= c < cols:
            r0, r1 = max(0, r - window), min(rows, r + window + 1)
            c0, c1 = max(0, c - window), min(cols, c + window + 1)
            out[i] = not _any_finite(costs, r0, r1, c0, c1)
    return out


@njit(cache=True, nogil=True)
def _any_finite(costs, r0, r1, c0, c1):
    """Whether costs[r0:r1, c0:c1] holds a finite value; stops at the first."""
    for r in range(r0, r1):
        for c in range(c0, c1):
            if costs[r, c] < np.inf:
                return True
    return False


def _in_pocket(ground: Ground, o: PlannerOptions, resolution_m: float) -> bool:
    disc_cells = math.pi * (o.capture_spacing_m / resolution_m) ** 2
    return not _finite_at_least(ground.costs.reshape(-1), math.ceil(disc_cells))


@njit(cache=True, nogil=True)
def _finite_at_least(values, count):
    """Whether at least count of values are finite; stops once they are."""
    seen = 0
    for i in range(values.shape[0]):
        if values[i] < np.inf:
            seen += 1
            if seen >= count:
                return True
    return seen >= count


def _ground_at(grid: AngleGrid, views: MapViews, robot_xy, options: PlannerOptions, radius_m):
    g = grid.geometry
    traversable = views.traversable(round(radius_m / g.resolution_m, 6))
    row, col = g.cell_of_point(*robot_xy)
    start: tuple[int, int] | None = (row, col)
    if not (g.contains(row, col) and traversable[row, col]):
        start = nearest_traversable(traversable, (row, col), options.start_snap_m / g.resolution_m)
    if start is None:
        return Ground(views, traversable, None, np.full(g.shape, np.inf))
    return Ground(views, traversable, start, path_costs(traversable, start, g.resolution_m))


def open_frontiers(grid: AngleGrid, ground: Ground, request: PlanRequest, o: PlannerOptions):
    """Reachable frontier goals, nearest by path first, each with its group's size and
    whether it is excluded (see excluded_mask)."""
    groups = ground.views.frontier_groups(o.frontier_min_size)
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
    radius = o.snap_radius_m / g.resolution_m
    moved = list(goals)
    for i in np.flatnonzero(near):
        centre = groups[goals[i].group_index].centroid_rc
        r, c = _nearest_clear(
            ground.traversable, ground.costs, centre[0], centre[1], radius, captures,
            o.capture_spacing_m, g.origin_x_m, g.origin_y_m, g.resolution_m,
        )  # fmt: skip
        if r >= 0:
            moved[i] = FrontierGoal(goals[i].group_index, (r, c), float(ground.costs[r, c]))
    moved.sort(key=lambda goal: (goal.cost_m, goal.group_index))
    return moved


@njit(cache=True, nogil=True)
def _nearest_clear(traversable, costs, cr, cc, radius, captures, spacing, ox, oy, res):
    """The reachable traversable cell nearest (cr, cc) within radius cells (inclusive) whose
    centre no capture lies within spacing metres of (strictly, as _mark_near); ties to the
    smallest (row, col); (-1, -1) if none. Only captures that can reach the window count."""
    rows, cols = traversable.shape
    r0 = max(0, math.ceil(cr - radius) - 1)
    r1 = min(rows, math.floor(cr + radius) + 2)
    c0 = max(0, math.ceil(cc - radius) - 1)
    c1 = min(cols, math.floor(cc + radius) + 2)
    lo_x, hi_x = ox + (c0 + 0.5) * res - spacing, ox + (c1 - 0.5) * res + spacing
    lo_y, hi_y = oy + (r0 + 0.5) * res - spacing, oy + (r1 - 0.5) * res + spacing
    near = np.zeros(captures.shape[0], dtype=np.bool_)
    for k in range(captures.shape[0]):
        near[k] = lo_x <= captures[k, 0] <= hi_x and lo_y <= captures[k, 1] <= hi_y
    spacing_sq = spacing * spacing
    radius_sq = radius * radius
    best = np.inf
    out_r, out_c = -1, -1
    for r in range(r0, r1):
        dr = r - cr
        y = oy + (r + 0.5) * res
        for c in range(c0, c1):
            if not traversable[r, c] or not costs[r, c] < np.inf:
                continue
            dc = c - cc
            d_sq = dr * dr + dc * dc
            if d_sq > radius_sq or d_sq >= best:
                continue
            x = ox + (c + 0.5) * res
            clear = True
            for k in range(captures.shape[0]):
                if near[k] and (x - captures[k, 0]) ** 2 + (y - captures[k, 1]) ** 2 < spacing_sq:
                    clear = False
                    break
            if clear:
                best = d_sq
                out_r, out_c = r, c
    return out_r, out_c


def excluded_mask(
    x: np.ndarray, y: np.ndarray, request: PlanRequest, o: PlannerOptions
) -> np.ndarray:
    """bool (n,): candidates near another robot's goal, a goal this robot failed to reach,
    or an earlier panorama."""
    goals = np.asarray(request.other_goals + request.failed_goals, dtype=np.float64)
    goals = goals.reshape(-1, 2)
    captures = np.asarray(request.captures, dtype=np.float64).reshape(-1, 2)
    excluded = np.zeros(len(x), dtype=bool)
    _mark_near(x, y, goals, o.exclusion_radius_m, True, excluded)
    _mark_near(x, y, captures, o.capture_spacing_m, False, excluded)
    return excluded


@njit(cache=True, nogil=True)
def _mark_near(x, y, points, radius, inclusive, out):
    """out[i] |= point i lies within radius of one of points (or at it, when inclusive).

    The points are sorted by x, and each (x[i], y[i]) is tested only against those whose x
    lies in a window a hair wider than the radius: a point outside it is farther than the
    radius in x alone, so the result is that of testing every pair."""
    r2 = radius * radius
    order = np.argsort(points[:, 0])
    px, py = points[order, 0], points[order, 1]
    reach = radius * (1.0 + 1e-9) + 1e-12
    for i in range(x.shape[0]):
        if out[i]:
            continue
        lo = np.searchsorted(px, x[i] - reach)
        hi = np.searchsorted(px, x[i] + reach, side="right")
        for k in range(lo, hi):
            d2 = (x[i] - px[k]) ** 2 + (y[i] - py[k]) ** 2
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
