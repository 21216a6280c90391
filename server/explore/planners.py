"""Goal selection (paper eq. 8) and the baselines, behind one Planner interface.

Every planner returns a Decision: the goal, the path to it, and the ranked candidates
with reward, cost and ratio, so a person can see why the goal was chosen. Policy (which
robot plans when, budgets, operator stops) belongs to the mission layer.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from server.explore.csqmi import BeamModel
from server.explore.frontier import choose_frontier_goal, frontier_groups
from server.explore.grid import AngleGrid
from server.explore.planning import (
    astar_path,
    candidate_cells,
    nearest_traversable,
    path_costs,
    traversable_mask,
)
from server.explore.reward import RewardSurface

# Termination reasons a planner can give; the mission layer adds its own (budget, stop).
NO_REACHABLE_CANDIDATE = "no reachable candidate"
EXPLORED = "best reward below threshold"
NO_FRONTIER = "no reachable frontier"
ROBOT_BLOCKED = "robot is not on traversable ground"


@dataclass(frozen=True)
class PlannerOptions:
    """Planner settings (metres, nats).

    cost_offset_m: added to every path length so the robot's own cell has a finite cost
    (eq. 8 divides by it) and a short hop is not preferred for its shortness alone.
    exclusion_radius_m: candidates this close to another robot's active goal are excluded.
    capture_spacing_m: candidates this close to an earlier panorama of the team are
    excluded. A beam's CSQMI hardly depends on how much unknown space lies beyond the known
    free space it crosses, so without this the reward / cost ratio favours creeping a few
    centimetres past the last panorama's range.
    min_reward: the planner stops when no candidate is worth at least this much (about
    the reward of 15 beams that each end in unseen space or an unseen side of a wall).
    refine_reward: once no reachable frontier is left (the free space is mapped), the
    angle planner keeps capturing new perspectives only while one is worth this much
    (about 200 beams ending on wall sides not seen yet). While frontiers remain, a frontier
    pose in a narrow corridor scores no more than a pose that sees old walls anew, so one
    threshold could not tell "explored" from "refining".
    """

    robot_radius_m: float = 0.2
    candidate_stride: int = 4
    cost_offset_m: float = 0.5
    exclusion_radius_m: float = 1.0
    capture_spacing_m: float = 1.0
    min_reward: float = 10.0
    refine_reward: float = 150.0
    top_k: int = 10
    beams: int = 360
    beam_subset: str = "all"
    model: BeamModel = field(default_factory=BeamModel)
    frontier_min_size: int = 15
    snap_radius_m: float = 2.0
    start_snap_m: float = 0.5

    def __post_init__(self) -> None:
        if self.candidate_stride < 1:
            raise ValueError("candidate stride must be >= 1 cell")
        if self.robot_radius_m < 0 or self.cost_offset_m <= 0:
            raise ValueError("robot radius must be >= 0 and the cost offset > 0")


@dataclass(frozen=True)
class ScoredCandidate:
    """One candidate pose and why it ranked where it did."""

    x_m: float
    y_m: float
    reward: float
    cost_m: float
    ratio: float
    excluded: bool = False

    def to_dict(self) -> dict:
        return {
            "x": round(self.x_m, 4),
            "y": round(self.y_m, 4),
            "reward": self.reward,
            "cost": self.cost_m,
            "ratio": self.ratio,
            "excluded": self.excluded,
        }


@dataclass(frozen=True)
class PlanRequest:
    """What a planner needs to choose one robot's next goal."""

    grid: AngleGrid
    robot_xy: tuple[float, float]
    other_goals: tuple[tuple[float, float], ...] = ()
    captures: tuple[tuple[float, float], ...] = ()
    robot: int = 0


@dataclass(frozen=True)
class Decision:
    """The record of one planning step. goal_xy is None when the planner stops."""

    planner: str
    robot: int
    robot_xy: tuple[float, float]
    goal_xy: tuple[float, float] | None
    path_xy: np.ndarray  # (n, 2) metres, robot to goal; empty when stopping
    reward: float
    cost_m: float
    candidates: tuple[ScoredCandidate, ...]
    candidate_count: int
    excluded_count: int
    termination: str | None
    seconds: dict[str, float]

    @property
    def ratio(self) -> float:
        return self.reward / self.cost_m if self.cost_m > 0 else 0.0

    def to_dict(self) -> dict:
        return {
            "planner": self.planner,
            "robot": self.robot,
            "robot_xy": list(self.robot_xy),
            "goal": None if self.goal_xy is None else list(self.goal_xy),
            "path": np.round(self.path_xy, 4).tolist(),
            "reward": self.reward,
            "cost": self.cost_m,
            "ratio": self.ratio,
            "candidates": [c.to_dict() for c in self.candidates],
            "candidate_count": self.candidate_count,
            "excluded_count": self.excluded_count,
            "termination": self.termination,
            "seconds": self.seconds,
        }


class Planner(ABC):
    """Chooses a robot's next capture pose from its own grid."""

    name: str

    def __init__(self, options: PlannerOptions | None = None):
        self.options = options or PlannerOptions()

    @abstractmethod
    def plan(self, request: PlanRequest) -> Decision: ...

    def observe(self, changed: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Tell the planner which cells of its grid changed (bool (rows, cols), from apply)."""


@dataclass(frozen=True)
class _Ground:
    """Where the robot can go: traversable mask, its start cell and path costs."""

    collapsed: np.ndarray
    traversable: np.ndarray
    start: tuple[int, int] | None
    costs: np.ndarray


def _ground(grid: AngleGrid, robot_xy, options: PlannerOptions) -> _Ground:
    g = grid.geometry
    radius_cells = round(options.robot_radius_m / g.resolution_m, 6)
    collapsed = grid.collapsed()
    traversable = traversable_mask(collapsed, radius_cells)
    row, col = g.cell_of_point(*robot_xy)
    start: tuple[int, int] | None = (row, col)
    if not (g.contains(row, col) and traversable[row, col]):
        start = nearest_traversable(traversable, (row, col), options.start_snap_m / g.resolution_m)
    if start is None:
        return _Ground(collapsed, traversable, None, np.full(g.shape, np.inf))
    return _Ground(collapsed, traversable, start, path_costs(traversable, start, g.resolution_m))


def _stop(name, request, reason, candidates=(), count=0, excluded=0, seconds=None) -> Decision:
    return Decision(
        name,
        request.robot,
        tuple(request.robot_xy),
        None,
        np.zeros((0, 2)),
        0.0,
        0.0,
        tuple(candidates),
        count,
        excluded,
        reason,
        seconds or {},
    )


def _open_frontiers(grid: AngleGrid, ground: _Ground, request: PlanRequest, o: PlannerOptions):
    """Reachable frontier goals, with the group sizes, not excluded (see _excluded)."""
    groups = frontier_groups(ground.collapsed, o.frontier_min_size)
    radius = o.snap_radius_m / grid.geometry.resolution_m
    goals = choose_frontier_goal(groups, ground.traversable, ground.costs, radius)
    out = []
    for goal in goals:
        x, y = grid.geometry.world_from_cell(*goal.goal_cell)
        # A frontier still there after a panorama at its goal cannot be seen from there.
        taken = bool(_excluded(np.array([x]), np.array([y]), request, o)[0])
        out.append((goal, float(x), float(y), groups[goal.group_index].size, taken))
    return out


def _excluded(x: np.ndarray, y: np.ndarray, request: PlanRequest, o: PlannerOptions) -> np.ndarray:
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


def _path_xy(grid: AngleGrid, ground: _Ground, goal: tuple[int, int]) -> np.ndarray:
    cells = astar_path(ground.traversable, ground.start, goal, grid.geometry.resolution_m)
    x, y = grid.geometry.world_from_cell(cells[:, 0], cells[:, 1])
    return np.stack([x, y], axis=1)


class CsqmiPlanner(Planner):
    """Eq. 8: the candidate maximising CSQMI reward / path cost.

    On a 4-layer grid this is the paper's angle-aware planner; on a 1-layer grid it is the
    occupancy-only CSQMI baseline. Rewards are cached per cell and recomputed only where
    an observed update can change them.
    """

    def __init__(self, options: PlannerOptions | None = None, surface: RewardSurface | None = None):
        """surface: a reward cache to use; planners whose grids are kept identical (a
        simulation with instant sharing) may share one, each update observed once."""
        super().__init__(options)
        self._surface: RewardSurface | None = surface
        self._name = "angle"  # "occupancy" once it has planned on a one-layer grid

    @property
    def name(self) -> str:  # type: ignore[override]
        return self._name

    def surface(self, grid: AngleGrid) -> RewardSurface:
        if self._surface is None or self._surface.geometry != grid.geometry:
            o = self.options
            self._surface = RewardSurface.for_grid(grid.geometry, o.beams, o.model, o.beam_subset)
        return self._surface

    def observe(self, changed: np.ndarray) -> None:
        if self._surface is not None:
            self._surface.invalidate(changed)

    def plan(self, request: PlanRequest) -> Decision:
        o = self.options
        grid = request.grid
        self._name = "angle" if grid.layers > 1 else "occupancy"
        g = grid.geometry
        t0 = time.perf_counter()
        ground = _ground(grid, request.robot_xy, o)
        if ground.start is None:
            return _stop(self.name, request, ROBOT_BLOCKED)
        cells = candidate_cells(ground.traversable, o.candidate_stride)
        cost = ground.costs[cells[:, 0], cells[:, 1]] if len(cells) else np.zeros(0)
        reachable = np.isfinite(cost)
        cells, cost = cells[reachable], cost[reachable] + o.cost_offset_m
        t1 = time.perf_counter()
        if len(cells) == 0:
            return _stop(self.name, request, NO_REACHABLE_CANDIDATE, seconds={"ground": t1 - t0})
        reward = self.surface(grid).evaluate(grid.probabilities, cells)
        t2 = time.perf_counter()
        x, y = g.world_from_cell(cells[:, 0], cells[:, 1])
        excluded = _excluded(x, y, request, o)
        ratio = reward / cost
        threshold = o.min_reward
        if not any(not f[-1] for f in _open_frontiers(grid, ground, request, o)):
            threshold = max(threshold, o.refine_reward)
        eligible = ~excluded & (reward >= threshold)
        order = np.argsort(-ratio, kind="stable")
        top = order[: o.top_k]
        if eligible.any():
            best = int(order[np.flatnonzero(eligible[order])[0]])
            if best not in top:
                top = np.append(top, best)
        records = tuple(
            ScoredCandidate(
                float(x[i]),
                float(y[i]),
                float(reward[i]),
                float(cost[i]),
                float(ratio[i]),
                bool(excluded[i]),
            )
            for i in top
        )
        seconds = {"ground": t1 - t0, "reward": t2 - t1}
        n_excluded = int(excluded.sum())
        if not eligible.any():
            reason = EXPLORED if (~excluded).any() else NO_REACHABLE_CANDIDATE
            return _stop(self.name, request, reason, records, len(cells), n_excluded, seconds)
        goal = (int(cells[best, 0]), int(cells[best, 1]))
        path = _path_xy(grid, ground, goal)
        seconds["total"] = time.perf_counter() - t0
        return Decision(
            self.name,
            request.robot,
            tuple(request.robot_xy),
            (float(x[best]), float(y[best])),
            path,
            float(reward[best]),
            float(cost[best]),
            records,
            len(cells),
            n_excluded,
            None,
            seconds,
        )


class FrontierPlanner(Planner):
    """Yamauchi's frontier exploration: the nearest reachable frontier group by path length."""

    name = "frontier"

    def plan(self, request: PlanRequest) -> Decision:
        o = self.options
        grid = request.grid
        g = grid.geometry
        t0 = time.perf_counter()
        ground = _ground(grid, request.robot_xy, o)
        if ground.start is None:
            return _stop(self.name, request, ROBOT_BLOCKED)
        records, chosen = [], None
        for goal, x, y, size, taken in _open_frontiers(grid, ground, request, o):
            cost = goal.cost_m + o.cost_offset_m
            records.append(ScoredCandidate(x, y, float(size), cost, size / cost, taken))
            if chosen is None and not taken:
                chosen, chosen_size = goal, float(size)
        top = tuple(records[: o.top_k])
        seconds = {"total": time.perf_counter() - t0}
        excluded = sum(r.excluded for r in records)
        if chosen is None:
            return _stop(self.name, request, NO_FRONTIER, top, len(records), excluded, seconds)
        x, y = g.world_from_cell(*chosen.goal_cell)
        path = _path_xy(grid, ground, chosen.goal_cell)
        return Decision(
            self.name,
            request.robot,
            tuple(request.robot_xy),
            (float(x), float(y)),
            path,
            chosen_size,
            chosen.cost_m + o.cost_offset_m,
            top,
            len(records),
            excluded,
            None,
            seconds,
        )


class AugmentedFrontierPlanner(FrontierPlanner):
    """Frontier exploration whose trajectory is later re-sampled with more panoramas.

    It drives exactly like FrontierPlanner; `capture_points` places a given number of
    panoramas evenly along the travelled path (SPEC 1.5).
    """

    name = "augmented-frontier"

    @staticmethod
    def capture_points(path_xy: np.ndarray, count: int) -> np.ndarray:
        return evenly_spaced_points(path_xy, count)


def evenly_spaced_points(path_xy: np.ndarray, count: int) -> np.ndarray:
    """(count, 2) points at equal arc-length spacing along a polyline, both ends included."""
    path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if count < 1 or len(path) == 0:
        return np.zeros((0, 2))
    if count == 1 or len(path) == 1:
        return path[:1].repeat(count, axis=0)
    steps = np.hypot(*np.diff(path, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    targets = np.linspace(0.0, arc[-1], count)
    return np.stack([np.interp(targets, arc, path[:, 0]), np.interp(targets, arc, path[:, 1])], 1)
