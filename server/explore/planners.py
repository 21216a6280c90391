"""Goal selection (paper eq. 8) and the baselines, behind one Planner interface.

Every planner returns a Decision: the goal, the path to it, and the ranked candidates
with reward, cost and ratio, so a person can see why the goal was chosen. Policy (which
robot plans when, budgets, operator stops) belongs to the mission layer. The records a
planner takes and returns are in decision.py, the ground it plans on in ground.py; this
module is where the mission layer finds them all.
"""

from __future__ import annotations

import itertools
import math
import time
from abc import ABC, abstractmethod
from dataclasses import replace

import numpy as np

from server.explore.decision import (
    EXPLORED,
    LIFTS_LITTLE,
    NO_FRONTIER,
    NO_REACHABLE_CANDIDATE,
    REFINE_BUDGET_SPENT,
    ROBOT_BLOCKED,
    Decision,
    PlannerOptions,
    PlanRequest,
    ScoredCandidate,
)
from server.explore.grid import AngleGrid
from server.explore.ground import (
    Ground,
    MapViews,
    excluded_mask,
    ground_out_of_trap,
    near_any,
    open_frontiers,
    path_xy,
    robot_ground,
)
from server.explore.planning import candidate_cells, path_costs, skeleton_cells
from server.explore.reward import RewardSurface

__all__ = [
    "EXPLORED",
    "NO_FRONTIER",
    "NO_REACHABLE_CANDIDATE",
    "ROBOT_BLOCKED",
    "AugmentedFrontierPlanner",
    "CsqmiPlanner",
    "Decision",
    "FrontierPlanner",
    "PlanRequest",
    "Planner",
    "PlannerOptions",
    "ScoredCandidate",
    "evenly_spaced_points",
]


class Planner(ABC):
    """Chooses a robot's next capture pose from its own grid."""

    name: str

    def __init__(self, options: PlannerOptions | None = None):
        self.options = options or PlannerOptions()
        self._views: MapViews | None = None
        """The map's views at the last plan, for the next robot planned on the same map."""

    def plan(self, request: PlanRequest) -> Decision:
        """The next goal from the robot's ground; if there is none and the map has closed
        the robot off from the team's earlier panoramas, a goal outside its trap
        (ground.ground_out_of_trap)."""
        t0 = time.perf_counter()
        self._views = MapViews.of(request.grid, self._views)
        ground = robot_ground(request.grid, request.robot_xy, self.options, self._views)
        if ground.start is None:
            return _stop(self.name, request, ROBOT_BLOCKED)
        decision = _noting(self.decide(request, ground, t0), ground)
        if decision.goal_xy is not None:
            return decision
        wider = ground_out_of_trap(request.grid, ground, request, self.options)
        if wider is None:
            return decision
        escape = self.decide(request, wider, t0)  # its seconds count both attempts
        return _noting(escape, wider) if escape.goal_xy is not None else decision

    @abstractmethod
    def decide(self, request: PlanRequest, ground: Ground, t0: float) -> Decision:
        """The decision on this ground; t0: when planning began (perf_counter)."""

    def observe(self, changed: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Tell the planner which cells of its grid changed (bool (rows, cols), from apply)."""


def _noting(decision: Decision, ground: Ground) -> Decision:
    """The decision with its ground's note (why it planned at half the clearance), if any."""
    return decision if ground.note is None else replace(decision, ground_detail=ground.note)


def _refine_budget_spent(request: PlanRequest, o: PlannerOptions) -> str | None:
    """Why the refining budget is spent (the counts, and the walls' share with
    refine_budget_share), or None while it is not."""
    if o.refine_budget is None or request.panoramas_by_phase is None:
        return None
    explored, refined = request.panoramas_by_phase
    if refined < o.refine_budget * explored:
        return None
    detail = f"{refined} refining panoramas >= {o.refine_budget:g} x {explored} exploring"
    if o.refine_budget_share is None:
        return detail
    share = request.poorly_imaged() if request.poorly_imaged is not None else None
    if share is None or share >= o.refine_budget_share:
        return None
    return f"{detail}, and {_under_20px(share, o.refine_budget_share, 'known wall')}"


def _under_20px(share: float, bar: float, what: str) -> str:
    """A wall share read against its bar, as the stop reasons give it."""
    return f"{100 * share:.1f} % of {what} is under 20 px, < {100 * bar:g} %"


def _stop(
    name, request, reason, candidates=(), count=0, excluded=0, seconds=None, detail=None, unit="m"
) -> Decision:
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
        unit,
        stop_detail=detail,
    )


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
        self._collapsed: RewardSurface | None = None
        self._name = "angle"  # "occupancy" once it has planned on a one-layer grid

    @property
    def name(self) -> str:  # type: ignore[override]
        return self._name

    def surface(self, grid: AngleGrid) -> RewardSurface:
        if self._surface is None or self._surface.geometry != grid.geometry:
            self._surface = self._new_surface(grid)
        return self._surface

    def collapsed_surface(self, grid: AngleGrid) -> RewardSurface:
        """The reward cache of the grid's collapsed one-layer view (p = max over layers), with
        exploring candidates' beam model (explore_range_m)."""
        if self._collapsed is None or self._collapsed.geometry != grid.geometry:
            self._collapsed = self._new_surface(grid, self.options.explore_range_m)
        return self._collapsed

    def _new_surface(self, grid: AngleGrid, range_m: float | None = None) -> RewardSurface:
        o = self.options
        model = o.model if range_m is None else replace(o.model, z_max_m=range_m)
        return RewardSurface.for_grid(grid.geometry, o.beams, model, o.beam_subset)

    def observe(self, changed: np.ndarray) -> None:
        for surface in (self._surface, self._collapsed):
            if surface is not None:
                surface.invalidate(changed)

    def _rewards(self, grid: AngleGrid, cells: np.ndarray, exploring: np.ndarray) -> np.ndarray:
        """CSQMI at the candidates: on the grid's layers, or for exploring candidates (with
        explore_collapsed, or explore_range_m) on its collapsed view, as a one-layer grid
        would score them."""
        o = self.options
        layers = grid.opaque_probabilities if o.opaque_walls else grid.probabilities
        apart = (o.explore_collapsed and grid.layers > 1) or o.explore_range_m is not None
        if not (apart and exploring.any()):
            return self.surface(grid).evaluate(layers, cells)
        reward = np.empty(len(cells))
        collapsed = self.collapsed_surface(grid)
        reward[exploring] = collapsed.evaluate(
            lambda: grid.max_probability()[None], cells[exploring]
        )
        if o.explore_views is not None:
            extra = self.surface(grid).evaluate(layers, cells[exploring]) - reward[exploring]
            reward[exploring] += o.explore_views * np.maximum(extra, 0.0)
        if (~exploring).any():
            reward[~exploring] = self.surface(grid).evaluate(layers, cells[~exploring])
        return reward

    def _collapsed_rewards(self, grid: AngleGrid, cells: np.ndarray) -> np.ndarray:
        """CSQMI at the candidates on the grid's collapsed one-layer view."""
        if grid.layers == 1 and self.options.explore_range_m is None:
            return self.surface(grid).evaluate(grid.probabilities, cells)
        return self.collapsed_surface(grid).evaluate(lambda: grid.max_probability()[None], cells)

    def plan(self, request: PlanRequest) -> Decision:
        self._name = "angle" if request.grid.layers > 1 else "occupancy"
        return super().plan(request)

    def decide(self, request: PlanRequest, ground: Ground, t0: float) -> Decision:
        o = self.options
        grid = request.grid
        g = grid.geometry
        frontiers = open_frontiers(grid, ground, request, o)
        lattice = o.candidates == "grid"
        sample = candidate_cells if lattice else skeleton_cells
        cells = sample(ground.traversable, o.candidate_stride)
        cells = _with_frontier_goals(cells, frontiers, o.candidate_stride, lattice)
        path_m = ground.costs[cells[:, 0], cells[:, 1]] if len(cells) else np.zeros(0)
        reachable = np.isfinite(path_m)
        cells, cost = cells[reachable], o.candidate_cost(path_m[reachable])
        t1 = time.perf_counter()
        if len(cells) == 0:
            return _stop(self.name, request, NO_REACHABLE_CANDIDATE, seconds={"ground": t1 - t0})
        x, y = g.world_from_cell(cells[:, 0], cells[:, 1])
        exploring = self._exploring(x, y, frontiers)
        if o.explore_reward is not None and o.refine_while_exploring:
            exploring |= self._collapsed_rewards(grid, cells) >= o.explore_reward
        reward = self._rewards(grid, cells, exploring)
        t2 = time.perf_counter()
        excluded = excluded_mask(x, y, request, o)
        threshold = np.where(exploring, o.min_reward, o.refine_reward)
        eligible = ~excluded & (reward >= threshold)
        ratio = reward / cost
        if o.team_regions is not None and len(request.other_goals) and eligible.any():
            mine = eligible & _nearer_to_robot(x, y, request)
            if mine.any() and ratio[mine].max() >= o.team_regions * ratio[eligible].max():
                eligible = mine
        held = np.zeros_like(eligible)
        if o.explore_first and (eligible & exploring).any():
            held = eligible & ~exploring
            eligible &= exploring
            if o.refine_margin is not None:
                eligible |= held & (ratio >= o.refine_margin * ratio[eligible].max())
        poor_notes = ()
        if not eligible.any():
            bar, poor_notes = self._lowered_bar(request, reward, ~exploring & ~excluded)
            if bar is not None:
                threshold = np.where(exploring, o.min_reward, bar)
                eligible = ~excluded & (reward >= threshold)
        if o.leave_weight is not None and (eligible & exploring).any():
            cost = cost + _left_behind(ground, cells, ratio, eligible & exploring, frontiers, g, o)
            ratio = reward / cost
        order = np.argsort(-ratio, kind="stable")
        top = order[: o.top_k]
        best = int(order[np.flatnonzero(eligible[order])[0]]) if eligible.any() else None
        # Both margins measure from the chosen exploring candidate, the best chosen ratio.
        if best is not None and exploring[best] and o.explore_near_margin is not None:
            best = _cheapest_within(ratio, cost, eligible & exploring, best, o.explore_near_margin)
        if best is not None and exploring[best] and o.explore_rich_margin is not None:
            best = _cheapest_within(reward, cost, eligible & exploring, best, o.explore_rich_margin)
        ordered = None
        if best is not None and exploring[best] and o.explore_order > 1:
            pool = eligible & exploring
            best, ordered = _first_in_order(ground, cells, reward, ratio, pool, best, g, o)
        spent = None
        if best is not None and not exploring[best]:
            spent = _refine_budget_spent(request, o)
        if spent is not None:
            best = None
        lift = None
        if (
            best is not None and not exploring[best] and o.refine_order == "pixels"
            and not _team_exploring(request, frontiers, o)
        ):  # fmt: skip
            best, lift = self._most_lifting(
                request, x, y, cost, exploring, order[eligible[order]], best
            )
        touring = o.tour_while_exploring or (best is not None and not exploring[best])
        if best is not None and o.tour_stops > 1 and touring and lift is None:
            best = _tour_first_stop(ground, cells, reward, cost, order[eligible[order]], g, o)
        if best is not None and best not in top:
            top = np.append(top, best)
        records = tuple(
            ScoredCandidate(
                float(x[i]), float(y[i]), float(reward[i]), float(cost[i]), float(ratio[i]),
                bool(excluded[i]),
            )
            for i in top
        )  # fmt: skip
        seconds = {"ground": t1 - t0, "reward": t2 - t1}
        counts = (len(cells), int(excluded.sum()))
        if spent is not None:
            return _stop(
                self.name, request, REFINE_BUDGET_SPENT, records, *counts, seconds, spent,
                o.cost_unit,
            )  # fmt: skip
        if best is None and lift is not None:
            detail = (
                f"the best refining view lifts {lift} poorly imaged wall segments "
                f"< lift bar {o.refine_min_lift}"
            )
            return _stop(
                self.name, request, LIFTS_LITTLE, records, *counts, seconds, detail, o.cost_unit
            )
        if best is None:
            reason, detail = _why_stopped(reward, threshold, excluded, request, o)
            detail += "".join(poor_notes)
            return _stop(self.name, request, reason, records, *counts, seconds, detail, o.cost_unit)
        path = path_xy(grid, ground, (int(cells[best, 0]), int(cells[best, 1])))
        seconds["total"] = time.perf_counter() - t0
        goal = (float(x[best]), float(y[best]))
        phase = "explore" if exploring[best] else "refine"
        waiting = held & ~eligible & (ratio > ratio[best])
        return Decision(
            self.name, request.robot, tuple(request.robot_xy), goal, path, float(reward[best]),
            float(cost[best]), records, *counts, None, seconds, o.cost_unit, phase,
            float(threshold[best]), lift=lift, order_detail=ordered,
            choice_detail=_refining_views_waiting(waiting, ratio, x, y),
        )  # fmt: skip

    def _lowered_bar(
        self, request: PlanRequest, reward, refining
    ) -> tuple[float | None, tuple[str, ...]]:
        """For when no candidate is worth refine_reward: the first lower bar that the known
        walls' quality allows and some refining candidate reaches (refine_poor_reward by the
        count, then refine_full_reward by the full segments), or None, with a note for each
        share read below its bar. A share is asked for only when its bar would make a
        refining candidate eligible: the map's quality takes about 0.7 s on willow, and a
        mission's last decisions mostly find nothing worth even that bar."""
        o = self.options
        bars = (
            (o.refine_poor_reward, o.refine_poor_share, request.poorly_imaged, "known wall"),
            (
                o.refine_full_reward, o.refine_full_share, request.full_poorly_imaged,
                "the full known wall segments",
            ),
        )  # fmt: skip
        notes = []
        for bar, least, ask, what in bars:
            if None in (bar, least, ask) or not (refining & (reward >= bar)).any():
                continue
            share = ask()
            if share is not None and share >= least:
                return bar, tuple(notes)
            if share is not None:
                notes.append(f" ({_under_20px(share, least, what)})")
        return None, tuple(notes)

    def _most_lifting(
        self, request: PlanRequest, x, y, cost, exploring, ranked, best: int
    ) -> tuple[int | None, int | None]:
        """The refining candidate, among the refine_pool best eligible by reward / cost, that
        lifts the most poorly imaged known wall per cost, and its lift; (best, None) if none
        lifts any or the request cannot tell; (None, the pool's best lift) if that is under
        refine_min_lift."""
        if request.wall_gains is None:
            return best, None
        pool = ranked[~exploring[ranked]][: self.options.refine_pool]
        gains = request.wall_gains(np.stack([x[pool], y[pool]], axis=1))
        if gains is None:
            return best, None
        most = int(gains.max(initial=0))
        bar = self.options.refine_min_lift
        if bar is not None and most < bar:
            return None, most
        if most == 0:
            return best, None
        cost = cost[pool]
        o = self.options
        if o.refine_drive_weight is not None and o.cost == "time":
            cost = o.capture_s + (cost - o.capture_s) * (o.refine_drive_weight / o.drive_weight)
        k = int(np.argmax(gains / cost))
        return int(pool[k]), int(gains[k])

    def _exploring(self, x: np.ndarray, y: np.ndarray, frontiers) -> np.ndarray:
        """bool (n,): candidates that explore, and so need only min_reward."""
        o = self.options
        open_goals = [(fx, fy) for _, fx, fy, _, taken in frontiers if not taken]
        if o.explore_nearest is not None:  # open_frontiers gives them nearest first
            open_goals = open_goals[: o.explore_nearest]
        goals = np.array(open_goals)
        if not o.refine_while_exploring:  # the paper code's rule: all or nothing
            return np.full(len(x), len(goals) > 0)
        return near_any(x, y, goals, o.frontier_reach_m)


def _left_behind(ground, cells, ratio, candidates, frontiers, g, o: PlannerOptions) -> np.ndarray:
    """What each candidate (n,) adds to the drive back to the nearest open frontier's best
    candidate (by reward / cost), times leave_weight, in the cost's unit (seconds at
    speed_mps, or metres): its path to that candidate less the robot's, when positive.
    Zero when no candidate is near that frontier."""
    nearest = next(((fx, fy) for _, fx, fy, _, taken in frontiers if not taken), None)
    extra = np.zeros(len(cells))
    if nearest is None:
        return extra
    x, y = g.world_from_cell(cells[:, 0], cells[:, 1])
    near = candidates & near_any(x, y, np.array([nearest]), o.frontier_reach_m)
    if not near.any():
        return extra
    left = int(np.flatnonzero(near)[np.argmax(ratio[near])])
    back = path_costs(
        ground.traversable, (int(cells[left, 0]), int(cells[left, 1])), g.resolution_m
    )
    from_robot = ground.costs[cells[left, 0], cells[left, 1]]
    # Every candidate is reachable from the robot, so from the left one too: all finite.
    metres = np.maximum(back[cells[:, 0], cells[:, 1]] - from_robot, 0.0)
    return o.leave_weight * (metres / o.speed_mps if o.cost == "time" else metres)


def _team_exploring(request: PlanRequest, frontiers, o: PlannerOptions) -> bool:
    """Whether a teammate is headed for an open frontier (its goal within frontier_reach_m
    of one's goal): the team is still exploring, and a refining view's CSQMI, which counts
    the unknown space it maps too, ranks it better than its pixels on known walls."""
    if not request.other_goals or not frontiers:
        return False
    goals = np.asarray(request.other_goals, dtype=np.float64).reshape(-1, 2)
    points = np.array([(fx, fy) for _, fx, fy, _, _ in frontiers])
    return bool(near_any(goals[:, 0], goals[:, 1], points, o.frontier_reach_m).any())


def _nearer_to_robot(x: np.ndarray, y: np.ndarray, request: PlanRequest) -> np.ndarray:
    """bool (n,): candidates nearer the robot than every teammate's goal (straight line)."""
    rx, ry = request.robot_xy
    own = np.hypot(x - rx, y - ry)
    goals = np.asarray(request.other_goals, dtype=np.float64).reshape(-1, 2)
    others = np.hypot(x[:, None] - goals[None, :, 0], y[:, None] - goals[None, :, 1]).min(axis=1)
    return own <= others


def _with_frontier_goals(cells: np.ndarray, frontiers, stride: int, lattice: bool) -> np.ndarray:
    """The sampled candidates and every open frontier's goal cell not among them: off the
    lattice (every stride-th traversable cell) when the sample is that lattice, else not
    sampled. A frontier seen down a gap narrower than the stride would otherwise have no
    candidate near its goal, and the mission would end with it unexplored."""
    goals = np.array([goal.goal_cell for goal, *_, taken in frontiers if not taken], np.int64)
    goals = goals.reshape(-1, 2)
    if lattice:
        missing = (goals[:, 0] % stride != 0) | (goals[:, 1] % stride != 0)
    else:
        sampled = {(int(r), int(c)) for r, c in cells}
        missing = np.array([(int(r), int(c)) not in sampled for r, c in goals], np.bool_)
    if not missing.any():
        return cells
    return np.concatenate([cells, np.unique(goals[missing], axis=0)])


def _tour_stops(x: np.ndarray, y: np.ndarray, ranked: np.ndarray, o: PlannerOptions) -> list:
    """Up to tour_stops of the ranked candidates, best first, each at least
    capture_spacing_m from those before it (a panorama excludes its neighbours anyway)."""
    stops: list[int] = []
    for i in ranked:
        if all(math.hypot(x[i] - x[j], y[i] - y[j]) >= o.capture_spacing_m for j in stops):
            stops.append(int(i))
            if len(stops) == o.tour_stops:
                break
    return stops


def _cheapest_within(
    score: np.ndarray, cost: np.ndarray, chosen: np.ndarray, anchor: int, margin: float
) -> int:
    """The cheapest of the chosen candidates whose score (reward / cost for
    explore_near_margin, reward for explore_rich_margin) is at least (1 - margin) x the
    anchor's; ties by score, then by index."""
    within = np.flatnonzero(chosen & (score >= (1.0 - margin) * score[anchor]))
    return int(within[np.lexsort((-score[within], cost[within]))[0]])


def _best_tour(reward: np.ndarray, first: np.ndarray, leg: np.ndarray) -> tuple[int, ...]:
    """The ordered visit (indices into the k stops, any non-empty subset) with the most total
    reward per total cost; first[i]: cost from the robot to stop i, leg[i, j]: from i to j.
    Brute force: at most 325 orders for 5 stops. Ties go to the earlier order."""
    k = len(reward)
    best, best_value = (0,), -np.inf
    for size in range(1, k + 1):
        for tour in itertools.permutations(range(k), size):
            total = first[tour[0]] + sum(leg[a, b] for a, b in itertools.pairwise(tour))
            value = sum(reward[i] for i in tour) / total
            if value > best_value:
                best, best_value = tour, value
    return best


def _tour_first_stop(ground, cells, reward, cost, ranked, g, o: PlannerOptions) -> int:
    """The candidate to go to first on the best short tour through the best candidates."""
    x, y = g.world_from_cell(cells[:, 0], cells[:, 1])
    stops = _tour_stops(x, y, ranked, o)
    if len(stops) == 1:
        return stops[0]
    leg = o.candidate_cost(_legs_m(ground, cells[stops], g))
    tour = _best_tour(reward[stops], cost[stops], leg)
    return stops[tour[0]]


def _legs_m(ground, stops: np.ndarray, g) -> np.ndarray:
    """(k, k) path metres on the ground from each of the stops' cells (k, 2) to each."""
    rows, cols = stops[:, 0], stops[:, 1]
    return np.stack(
        [
            path_costs(ground.traversable, start, g.resolution_m)[rows, cols]
            for start in zip(rows.tolist(), cols.tolist(), strict=True)
        ]
    )


def _soonest_order(value: np.ndarray, first_s: np.ndarray, leg_s: np.ndarray) -> tuple[int, ...]:
    """The order of all the views that takes their value soonest: the least sum over the
    views of value x the mission time at which its capture ends; first_s[i]: the time to
    reach and capture view i from the robot, leg_s[i, j]: from view i to view j and its
    capture. Brute force (720 orders for 6 views); ties go to the earlier order, so the
    given order wins a tie."""
    best, best_total = tuple(range(len(value))), np.inf
    for order in itertools.permutations(range(len(value))):
        t = first_s[order[0]]
        total = value[order[0]] * t
        for a, b in itertools.pairwise(order):
            t += leg_s[a, b]
            total += value[b] * t
        if total < best_total:
            best, best_total = order, total
    return best


def _first_in_order(ground, cells, value, score, pool, best: int, g, o) -> tuple[int, str | None]:
    """The view to take first of explore_order views of the pool (best, then the next best
    by score, each more than two frontier reaches from those before it), in the order that
    takes their value soonest (_soonest_order, on the mission-time cost) or, with
    explore_order_by "drive", in the shortest drive through them ("reward-then-drive": the
    shortest drive once they are all the pool's views); and, when that is not best, the
    decision's order_detail saying why."""
    x, y = g.world_from_cell(cells[:, 0], cells[:, 1])

    def apart(v: int) -> np.ndarray:
        return np.hypot(x - x[v], y - y[v]) > 2 * o.frontier_reach_m

    views = [best]
    free = pool & apart(best)
    while len(views) < o.explore_order and free.any():
        views.append(int(np.flatnonzero(free)[np.argmax(score[free])]))
        free &= apart(views[-1])
    if len(views) == 1:
        return best, None
    last = not free.any()  # the views are the pool's last: all of them are to be taken
    by = o.explore_order_by
    if by == "reward-then-drive":
        by = "drive" if last else "reward"
    leg_m = _legs_m(ground, cells[views], g)
    first_m = ground.costs[cells[views, 0], cells[views, 1]]
    if by == "drive":
        order, how = _shortest_drive(first_m, leg_m), "in the shortest drive through them"
    else:
        order = _soonest_order(value[views], o.candidate_cost(first_m), o.candidate_cost(leg_m))
        how = "in the order that takes their reward soonest"
    if order[0] == 0:
        return best, None
    detail = (
        f"first of {'the last ' if last else ''}{len(views)} exploring views {how}; the best "
        f"by reward / cost, at ({x[best]:.1f}, {y[best]:.1f}) m, is view {order.index(0) + 1}"
    )
    return views[order[0]], detail


def _shortest_drive(first_m: np.ndarray, leg_m: np.ndarray) -> tuple[int, ...]:
    """The order of all the views with the shortest open drive from the robot; first_m[i]:
    the drive to view i, leg_m[i, j]: from view i to view j. Brute force; ties go to the
    earlier order."""

    def drive(order: tuple[int, ...]) -> float:
        return first_m[order[0]] + sum(leg_m[a, b] for a, b in itertools.pairwise(order))

    return min(itertools.permutations(range(len(first_m))), key=drive)


def _refining_views_waiting(waiting: np.ndarray, ratio, x, y) -> str | None:
    """What the choice of an exploring view passed over: the refining views that rank
    higher by reward / cost, held back while frontiers remain (explore_first)."""
    if not waiting.any():
        return None
    i = int(np.flatnonzero(waiting)[np.argmax(ratio[waiting])])
    n = int(waiting.sum())
    views = "1 refining view ranks" if n == 1 else f"{n} refining views rank"
    return (
        f"the best exploring view; {views} higher by reward / cost (the best {ratio[i]:.1f}, "
        f"at ({x[i]:.2f}, {y[i]:.2f}) m) and {'waits' if n == 1 else 'wait'} while frontiers "
        "remain"
    )


def _floor1(value: float) -> str:
    """value with one decimal, rounded down, so a reward just under a threshold never reads
    as equal to it (89.96 -> "89.9", not "90.0")."""
    return f"{math.floor(value * 10) / 10:.1f}"


def _taken(request: PlanRequest, o: PlannerOptions) -> str:
    """Where excluded candidates lie, as the stop reasons say it (see excluded_mask)."""
    goals = "a teammate's goal"
    if request.failed_goals:
        goals += ", a goal it failed to reach"
    return (
        f"within {o.exclusion_radius_m} m of {goals} "
        f"or {o.capture_spacing_m} m of an earlier panorama"
    )


def _why_stopped(
    reward, threshold, excluded, request: PlanRequest, o: PlannerOptions
) -> tuple[str, str]:
    """The stop reason and its numbers, when no candidate is eligible."""
    if excluded.all():
        return NO_REACHABLE_CANDIDATE, f"all {len(reward)} candidates lie {_taken(request, o)}"
    free = np.flatnonzero(~excluded)
    i = free[np.argmax(reward[free] - threshold[free])]
    kind = "minimum" if threshold[i] == o.min_reward else "refine"
    return EXPLORED, (
        f"best candidate {_floor1(reward[i])} nats < {kind} threshold {threshold[i]:g} nats"
    )


class FrontierPlanner(Planner):
    """Yamauchi's frontier exploration: the nearest reachable frontier group by path length."""

    name = "frontier"

    def decide(self, request: PlanRequest, ground: Ground, t0: float) -> Decision:
        o = self.options
        grid = request.grid
        g = grid.geometry
        records, chosen = [], None
        for goal, x, y, size, taken in open_frontiers(grid, ground, request, o):
            cost = goal.cost_m + o.cost_offset_m
            records.append(ScoredCandidate(x, y, float(size), cost, size / cost, taken))
            if chosen is None and not taken:
                chosen, chosen_size = goal, float(size)
        top = tuple(records[: o.top_k])
        seconds = {"total": time.perf_counter() - t0}
        excluded = sum(r.excluded for r in records)
        if chosen is None:
            detail = _why_no_frontier(ground, len(records), excluded, request, o)
            return _stop(
                self.name, request, NO_FRONTIER, top, len(records), excluded, seconds, detail
            )
        x, y = g.world_from_cell(*chosen.goal_cell)
        path = path_xy(grid, ground, chosen.goal_cell)
        open_groups = len(records) - excluded
        which = f"the nearest of {open_groups} open frontier groups"
        if open_groups == 1:
            which = "the only open frontier group"
        why = (
            f"{which} by path: {chosen.cost_m:.2f} m, {chosen_size:.0f} cells "
            "(frontier ranks by path, not by reward / cost)"
        )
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
            choice_detail=why,
        )


def _why_no_frontier(ground: Ground, reachable: int, excluded: int, request, o) -> str:
    """The numbers behind "no reachable frontier": the groups large enough to count, how
    many of them the robot can reach and how many of those are taken, and the smaller
    groups the size bar leaves out (an opening narrower than the bar is one of them)."""
    counted = len(ground.views.frontier_groups(o.frontier_min_size))
    parts = [f"{counted} frontier groups of >= {o.frontier_min_size} cells, {reachable} reachable"]
    if excluded:
        parts.append(f"{excluded} of those {_taken(request, o)}")
    smaller = [g.size for g in ground.views.frontier_groups(1) if g.size < o.frontier_min_size]
    if smaller:
        parts.append(
            f"{len(smaller)} smaller groups left out (the largest {max(smaller)} cells, "
            f"frontier_min_size {o.frontier_min_size})"
        )
    return "; ".join(parts)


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
