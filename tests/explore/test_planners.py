"""Goal selection and the baselines on tiny hand-drawn worlds."""

import math
from dataclasses import replace
from itertools import pairwise, permutations

import numpy as np
import pytest
from rooms import ANGLES, RES, ROOM
from rooms import observe as _observe
from rooms import room_solid as _room_solid

from server.explore.geometry import OCCUPIED, GridGeometry
from server.explore.grid import AngleGrid
from server.explore.ground import excluded_mask as _excluded
from server.explore.ground import open_frontiers, robot_ground
from server.explore.planners import (
    EXPLORED,
    LIFTS_LITTLE,
    NO_FRONTIER,
    REFINE_BUDGET_SPENT,
    ROBOT_BLOCKED,
    CsqmiPlanner,
    FrontierPlanner,
    PlannerOptions,
    PlanRequest,
    evenly_spaced_points,
)
from server.explore.planning import candidate_cells, skeleton_cells
from server.explore.registry import grid_layers, make_planner, planner_spec
from server.explore.reward import RewardSurface
from server.robots.lidar import ground_truth_scan


def _first_plan(options: PlannerOptions):
    """The planner and its decision after one panorama from the left room's (1.5, 1.5)."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    planner = CsqmiPlanner(options)
    planner.observe(_observe(grid, _room_solid(), start))
    return planner, planner.plan(PlanRequest(grid, start, captures=(start,)))


def test_angle_planner_goes_through_the_door_to_unseen_space():
    start = (1.5, 1.5)
    planner, decision = _first_plan(PlannerOptions(candidate_stride=2))
    assert decision.termination is None
    assert decision.planner == "angle"
    # Every candidate is at least capture_spacing from the panorama just taken.
    assert math.dist(decision.goal_xy, start) >= 1.0
    # The record explains the choice: sorted by ratio, the goal's own numbers included.
    ratios = [c.ratio for c in decision.candidates[: planner.options.top_k]]
    assert ratios == sorted(ratios, reverse=True)
    assert any(math.isclose(c.ratio, decision.ratio) for c in decision.candidates)
    # The cost is mission time: the drive at the robot's speed plus the capture itself.
    assert decision.cost_unit == "s"
    drive_m = float(np.sum(np.hypot(*np.diff(decision.path_xy, axis=0).T)))
    o = planner.options
    assert o.drive_weight == 1.0
    assert decision.cost == pytest.approx(drive_m / o.speed_mps + o.capture_s, rel=1e-6)
    # It goes through the door, a frontier: exploring, at the minimum threshold.
    assert decision.phase == "explore" and decision.threshold == o.min_reward
    # The path starts at the robot and ends at the goal, along traversable cells.
    assert np.allclose(decision.path_xy[-1], decision.goal_xy)
    assert math.dist(decision.path_xy[0], start) < 2 * RES


def test_other_robots_goals_are_excluded_and_marked():
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    planner = CsqmiPlanner(PlannerOptions(candidate_stride=2))
    planner.observe(_observe(grid, solid, start))
    first = planner.plan(PlanRequest(grid, start, captures=(start,)))
    second = planner.plan(PlanRequest(grid, start, other_goals=(first.goal_xy,), captures=(start,)))
    assert math.dist(second.goal_xy, first.goal_xy) > planner.options.exclusion_radius_m
    assert second.excluded_count > 0
    assert any(c.excluded for c in second.candidates)


def test_planner_stops_with_a_reason_when_everything_is_seen():
    solid = np.zeros((30, 30), dtype=bool)
    solid[:2, :] = solid[-2:, :] = solid[:, :2] = solid[:, -2:] = True
    geometry = GridGeometry(0.0, 0.0, RES, 30, 30)
    grid = AngleGrid(geometry, 1)  # one layer: one panorama sees every wall there is
    centre = (0.75, 0.75)
    ranges = ground_truth_scan(solid, geometry, *centre, ANGLES, 4.5)
    grid.apply(grid.panorama_update(*centre, 0.0, ANGLES, ranges, 4.5))
    planner = CsqmiPlanner(PlannerOptions(candidate_stride=1, capture_spacing_m=0.0))
    decision = planner.plan(PlanRequest(grid, centre))
    assert decision.goal_xy is None
    assert decision.termination == EXPLORED
    assert decision.candidate_count > 0
    # The reason carries its numbers: the best candidate and the threshold it missed.
    best = max(c.reward for c in decision.candidates if not c.excluded)
    shown = f"{math.floor(best * 10) / 10:.1f}"  # rounded down: never shown as the threshold
    assert decision.stop_detail == f"best candidate {shown} nats < refine threshold 35 nats"
    assert decision.stop_reason == f"{EXPLORED}: {decision.stop_detail}"


def test_the_papers_planner_divides_by_path_length_plus_the_offset():
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    planner = make_planner("paper", planner_spec("paper").options(candidate_stride=2))
    planner.observe(_observe(grid, solid, start))
    decision = planner.plan(PlanRequest(grid, start, captures=(start,)))
    drive_m = float(np.sum(np.hypot(*np.diff(decision.path_xy, axis=0).T)))
    assert decision.cost_unit == "m"
    assert decision.cost == pytest.approx(drive_m + planner.options.cost_offset_m, rel=1e-6)
    assert planner.options.refine_reward == 150 and not planner.options.refine_while_exploring
    assert not planner.options.opaque_walls  # the layers as the paper's code read them


@pytest.fixture
def lattice_only(monkeypatch):
    """Candidates on the stride lattice only, none at a frontier's goal: with
    frontier_reach_m 0 no candidate is then near a frontier."""
    import server.explore.planners as planners

    monkeypatch.setattr(planners, "_with_frontier_goals", lambda cells, *_: cells)


def test_refining_needs_the_refine_threshold_while_frontiers_remain(lattice_only):
    """With a frontier open, a candidate far from it needs refine_reward; the paper code's
    rule lets it through at min_reward."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    far = dict(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1e9)
    stopped = CsqmiPlanner(PlannerOptions(**far)).plan(PlanRequest(grid, start, captures=(start,)))
    assert stopped.goal_xy is None and "refine threshold" in stopped.stop_detail
    paper_rule = PlannerOptions(**far, refine_while_exploring=False)
    going = CsqmiPlanner(paper_rule).plan(PlanRequest(grid, start, captures=(start,)))
    assert going.goal_xy is not None and going.phase == "explore"


def test_a_candidate_that_maps_enough_unknown_space_explores_away_from_frontier_goals(
    lattice_only,
):
    """explore_reward: a candidate whose collapsed-view reward reaches it explores (needs
    only min_reward, scored on the collapsed view) even far from every frontier's goal."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    far = dict(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1e9)
    request = PlanRequest(grid, start, captures=(start,))
    assert CsqmiPlanner(PlannerOptions(**far)).plan(request).goal_xy is None
    planner = CsqmiPlanner(PlannerOptions(**far, explore_reward=50.0))
    going = planner.plan(request)
    assert going.goal_xy is not None and going.phase == "explore"
    assert going.threshold == planner.options.min_reward
    goal = np.array([ROOM.cell_of_point(*going.goal_xy)])
    collapsed = planner.collapsed_surface(grid).evaluate(grid.max_probability()[None], goal)
    assert collapsed[0] >= 50.0 and going.reward == pytest.approx(collapsed[0])
    # Nothing is worth an unreachable explore_reward: back to stopping.
    unreachable = CsqmiPlanner(PlannerOptions(**far, explore_reward=1e9))
    assert unreachable.plan(request).goal_xy is None


@pytest.mark.parametrize("layers", [4, 1])
def test_an_explore_range_scores_exploring_candidates_with_the_shorter_sensor(layers):
    """explore_range_m: an exploring candidate's reward is CSQMI on the collapsed view with
    z_max cut to the range, computed here by a reward surface of its own; refining
    candidates keep the model's range."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, layers)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    request = PlanRequest(grid, start, captures=(start,))
    options = PlannerOptions(candidate_stride=2, explore_range_m=2.0)
    going = CsqmiPlanner(options).plan(request)
    assert going.phase == "explore"
    goal = np.array([ROOM.cell_of_point(*going.goal_xy)])
    short = replace(options.model, z_max_m=2.0)
    collapsed = grid.max_probability()[None]
    expected = RewardSurface.for_grid(ROOM, options.beams, short).evaluate(collapsed, goal)
    assert going.reward == pytest.approx(expected[0], rel=1e-9)
    full = RewardSurface.for_grid(ROOM, options.beams, options.model).evaluate(collapsed, goal)
    assert 0 < going.reward < full[0]
    # Refining candidates (exploring ones priced out by min_reward) keep 4.5 m.
    refining = PlannerOptions(
        candidate_stride=2, explore_range_m=2.0, min_reward=1e9, refine_reward=1.0,
        refine_order="csqmi",
    )  # fmt: skip
    refined = CsqmiPlanner(refining).plan(request)
    assert refined.phase == "refine"
    cell = np.array([ROOM.cell_of_point(*refined.goal_xy)])
    layered = RewardSurface.for_grid(ROOM, options.beams, options.model)
    assert refined.reward == pytest.approx(layered.evaluate(grid.probabilities, cell)[0], rel=1e-9)


def test_opaque_walls_score_refining_candidates_on_the_opaque_layers():
    """opaque_walls: a refining candidate's reward is CSQMI on opaque_probabilities, which
    never exceeds the plain layers' where a grazing beam left a known wall free."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    # Every known wall read free from one unseen side, as a grazing beam would leave it.
    walls = grid.collapsed() == OCCUPIED
    unseen = walls & (grid.log_odds[0] == 0.0)
    grid.log_odds[0][unseen] = -5.0
    assert unseen.sum() > 20
    request = PlanRequest(grid, start, captures=(start,))
    refining = dict(candidate_stride=2, min_reward=1e9, refine_reward=1.0, refine_order="csqmi")
    opaque = CsqmiPlanner(PlannerOptions(**refining, opaque_walls=True)).plan(request)
    assert opaque.phase == "refine"
    cell = np.array([ROOM.cell_of_point(*opaque.goal_xy)])
    options = PlannerOptions()
    surface = RewardSurface.for_grid(ROOM, options.beams, options.model)
    expected = surface.evaluate(grid.opaque_probabilities(), cell)[0]
    assert opaque.reward == pytest.approx(expected, rel=1e-9)
    plain = RewardSurface.for_grid(ROOM, options.beams, options.model)
    assert opaque.reward < plain.evaluate(grid.probabilities(), cell)[0]


def test_an_explore_range_outside_the_beam_model_is_a_clear_error():
    with pytest.raises(ValueError, match=r"explore range must lie in \(0.5, 4.5\] m, got 6"):
        PlannerOptions(explore_range_m=6.0)


def test_a_mission_stored_before_opaque_walls_keeps_the_plain_layers():
    """A mission stored before opaque_walls existed stored the 90 / 75 nats bars set for
    the plain layers: it plans on them again. One that names the option keeps it, and a
    mission with nothing stored gets today's defaults."""
    from server.missions.parameters import options_document, planner_options

    old = options_document(planner_spec("angle").options(refine_reward=90.0))
    del old["opaque_walls"]
    kept = planner_options({"planner_options": old}, "angle")
    assert kept.opaque_walls is False and kept.refine_reward == 90.0
    named = {**old, "opaque_walls": True}
    assert planner_options({"planner_options": named}, "angle").opaque_walls is True
    fresh = planner_options({}, "angle")
    assert fresh.opaque_walls is True and fresh.refine_reward == 35.0


def test_a_missions_parameters_keep_the_explore_threshold_on_or_off():
    from server.missions.parameters import options_document, planner_options

    off = options_document(planner_spec("angle").options())
    assert off["explore_reward"] is None and off["refine_reward"] == 35.0
    on = options_document(planner_spec("angle").options(explore_reward=120.0))
    assert planner_options({"planner_options": on}, "angle").explore_reward == 120.0
    assert planner_options({"planner_options": off}, "angle").explore_reward is None
    assert off["refine_margin"] is None and off["tour_stops"] == 1
    tour = options_document(planner_spec("angle").options(refine_margin=2.0, tour_stops=3))
    kept = planner_options({"planner_options": tour}, "angle")
    assert (kept.refine_margin, kept.tour_stops, kept.tour_while_exploring) == (2.0, 3, True)


def test_a_robot_walled_in_is_reported_blocked():
    grid = AngleGrid(ROOM, 4)  # nothing known: no traversable cell anywhere
    decision = CsqmiPlanner().plan(PlanRequest(grid, (1.5, 1.5)))
    assert decision.termination == ROBOT_BLOCKED


def test_occupancy_planner_uses_a_one_layer_grid():
    assert grid_layers("occupancy") == 1 and grid_layers("angle") == 4
    solid = _room_solid()
    grid = AngleGrid(ROOM, 1)
    planner = make_planner("occupancy", PlannerOptions(candidate_stride=2))
    planner.observe(_observe(grid, solid, (1.5, 1.5)))
    assert planner.plan(PlanRequest(grid, (1.5, 1.5))).planner == "occupancy"


def test_frontier_planner_picks_the_nearest_frontier_then_stops():
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    planner = FrontierPlanner()
    xy = (1.5, 1.5)
    seen = [xy]
    for _ in range(30):
        _observe(grid, solid, xy)
        decision = planner.plan(PlanRequest(grid, xy))
        if decision.goal_xy is None:
            break
        costs = [c.cost for c in decision.candidates if not c.excluded]
        assert decision.cost == min(costs)
        xy = decision.goal_xy
        seen.append(xy)
    assert decision.termination == NO_FRONTIER
    assert any(x > 3.1 for x, _ in seen), "the robot went through the door"


def test_a_frontier_stop_names_the_groups_it_counted_and_those_too_small_to_count():
    from server.explore.frontier import frontier_groups

    grid = AngleGrid(ROOM, 4)
    xy = (1.5, 1.5)
    _observe(grid, _room_solid(), xy)
    sizes = [g.size for g in frontier_groups(grid.collapsed(), 1)]
    # Every group is under the bar: none counts, and the largest left out is named.
    bar = max(sizes) + 1
    stop = FrontierPlanner(PlannerOptions(frontier_min_size=bar)).plan(PlanRequest(grid, xy))
    assert stop.termination == NO_FRONTIER
    assert stop.stop_reason == (
        f"{NO_FRONTIER}: 0 frontier groups of >= {bar} cells, 0 reachable; {len(sizes)} "
        f"smaller groups left out (the largest {max(sizes)} cells, frontier_min_size {bar})"
    )
    # Groups that count but are all taken: each goal is already a teammate's.
    planner = FrontierPlanner(PlannerOptions(frontier_min_size=1, top_k=10_000))
    goals = planner.plan(PlanRequest(grid, xy)).candidates
    request = PlanRequest(grid, xy, other_goals=tuple((c.x_m, c.y_m) for c in goals))
    taken = planner.plan(request)
    assert taken.termination == NO_FRONTIER and taken.excluded_count == len(goals)
    assert taken.stop_detail == (
        f"{len(sizes)} frontier groups of >= 1 cells, {len(goals)} reachable; {len(goals)} of "
        "those within 1.0 m of a teammate's goal or 1.0 m of an earlier panorama"
    )


def test_a_goal_that_is_not_the_best_listed_candidate_says_why():
    """Frontier names the nearest group it took; the default names the refining views that
    rank above its exploring goal and wait for the frontiers, and they are in its list."""
    from server.missions.simulation import SimOptions, SimulatedMission
    from server.worlds.world import load_world

    lab = load_world("lab")
    frontier = SimulatedMission(lab, SimOptions(planner="frontier", max_panoramas=4)).run()
    for d in (d for d in frontier.decisions if d.goal_xy is not None):
        assert d.cost == min(c.cost for c in d.candidates if not c.excluded)  # the nearest
        n = d.candidate_count - d.excluded_count
        which = (
            "the only open frontier group" if n == 1 else f"the nearest of {n} open frontier groups"
        )
        assert d.choice_detail == (
            f"{which} by path: {d.cost - PlannerOptions().cost_offset_m:.2f} m, "
            f"{d.reward:.0f} cells (frontier ranks by path, not by reward / cost)"
        )
    default = SimulatedMission(lab, SimOptions(robots=2, max_panoramas=8)).run()
    waited = [d for d in default.decisions if d.choice_detail is not None]
    assert waited, "the lab with two robots has refining views waiting for the frontiers"
    refine_bar = PlannerOptions().refine_reward
    for d in waited:
        assert d.phase == "explore"
        above = [c for c in d.candidates if c.ratio > d.ratio and not c.excluded]
        waiting = [c for c in above if c.reward >= refine_bar]
        best = max(waiting, key=lambda c: c.ratio)
        assert f"(the best {best.ratio:.1f}, at ({best.x_m:.2f}, {best.y_m:.2f}) m)" in (
            d.choice_detail
        )
    for d in default.decisions:
        if d.phase == "explore" and d.choice_detail is None:
            # Nothing eligible ranks above it: listed ones higher are below the refine bar.
            above = [c for c in d.candidates if c.ratio > d.ratio and not c.excluded]
            assert all(c.reward < refine_bar for c in above)


def test_evenly_spaced_points_follow_the_path():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    points = evenly_spaced_points(path, 5)
    assert np.allclose(points, [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]])
    assert len(evenly_spaced_points(path, 0)) == 0


def test_unknown_planner_name_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown planner 'greedy'"):
        make_planner("greedy")


def test_exclusion_matches_a_distance_oracle():
    """Candidates within the exclusion radius of another robot's goal (inclusive) or closer
    than the capture spacing to a panorama are excluded, and no others."""
    rng = np.random.default_rng(5)
    x, y = rng.uniform(0, 10, 4000), rng.uniform(0, 10, 4000)
    goals = tuple(map(tuple, rng.uniform(0, 10, (3, 2))))
    captures = tuple(map(tuple, rng.uniform(0, 10, (40, 2))))
    options = PlannerOptions()
    request = PlanRequest(AngleGrid(GridGeometry(0, 0, 0.1, 100, 100)), (0.0, 0.0), goals, captures)
    expected = np.zeros(len(x), dtype=bool)
    for gx, gy in goals:
        expected |= np.hypot(x - gx, y - gy) <= options.exclusion_radius_m
    for cx, cy in captures:
        expected |= np.hypot(x - cx, y - cy) < options.capture_spacing_m
    np.testing.assert_array_equal(_excluded(x, y, request, options), expected)
    assert 0 < expected.sum() < len(x)


def test_a_refining_view_competes_while_exploring_when_it_beats_the_margin():
    """refine_margin: while a frontier is open, a refining candidate is still chosen when its
    reward / cost is at least the margin times the best exploring candidate's."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    request = PlanRequest(grid, start, captures=(start,))
    base = dict(candidate_stride=2, frontier_reach_m=0.3, refine_reward=10.0)
    held = CsqmiPlanner(PlannerOptions(**base)).plan(request)
    free = CsqmiPlanner(PlannerOptions(**base, explore_first=False)).plan(request)
    # In this room the best refining view beats the best exploring one, by a factor of 1.2-1.5.
    assert held.phase == "explore" and free.phase == "refine"
    assert 1.2 < free.ratio / held.ratio < 1.5
    low = CsqmiPlanner(PlannerOptions(**base, refine_margin=1.2)).plan(request)
    assert (low.goal_xy, low.phase) == (free.goal_xy, "refine")
    high = CsqmiPlanner(PlannerOptions(**base, refine_margin=1.5)).plan(request)
    assert (high.goal_xy, high.phase) == (held.goal_xy, "explore")
    with pytest.raises(ValueError, match="refine margin"):
        PlannerOptions(refine_margin=0.0)


def test_the_best_short_tour_may_start_at_a_lesser_view_on_the_way():
    """_best_tour against hand-computed tours: a far view worth 10 (cost 10) and a nearer
    one worth 4 (cost 5) on the way, 6 apart: alone 1.0 and 0.8 per unit, 0 then 1 is
    14 / 16, 1 then 0 is 14 / 11, the best, so the tour starts at the lesser view."""
    from server.explore.planners import _best_tour

    first = np.array([10.0, 5.0])
    leg = np.array([[0.0, 6.0], [6.0, 0.0]])
    assert _best_tour(np.array([10.0, 4.0]), first, leg) == (1, 0)
    # Far apart (a leg of 20), the single best view wins: 10 / 10 against 14 / 25.
    assert _best_tour(np.array([10.0, 4.0]), first, np.array([[0, 20.0], [20.0, 0]])) == (0,)
    # Against every order of every subset, taken one by one, on random instances.
    rng = np.random.default_rng(3)
    for _ in range(20):
        k = int(rng.integers(1, 5))
        reward, first = rng.uniform(1, 10, k), rng.uniform(1, 10, k)
        leg = rng.uniform(1, 10, (k, k))
        tour = _best_tour(reward, first, leg)
        value = reward[list(tour)].sum() / (
            first[tour[0]] + sum(leg[tour[n], tour[n + 1]] for n in range(len(tour) - 1))
        )
        for i in range(k):
            assert value >= reward[i] / first[i] - 1e-12
            for j in range(k):
                if i != j:
                    assert value >= (reward[i] + reward[j]) / (first[i] + leg[i, j]) - 1e-12


def test_a_tour_planner_goes_to_one_of_the_best_candidates():
    """tour_stops: the goal is one of the tour's stops, the best eligible candidates."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    request = PlanRequest(grid, start, captures=(start,))
    single = CsqmiPlanner(PlannerOptions(candidate_stride=2)).plan(request)
    tour = CsqmiPlanner(PlannerOptions(candidate_stride=2, tour_stops=3)).plan(request)
    assert tour.goal_xy is not None and tour.phase == single.phase
    assert tour.ratio <= single.ratio + 1e-12
    ranked = [(c.x_m, c.y_m) for c in single.candidates if not c.excluded]
    assert (round(tour.goal_xy[0], 4), round(tour.goal_xy[1], 4)) in [
        (round(x, 4), round(y, 4)) for x, y in ranked
    ]
    # While exploring, a tour for refining only leaves the single best goal as it is.
    refine_only = PlannerOptions(candidate_stride=2, tour_stops=3, tour_while_exploring=False)
    assert single.phase == "explore"
    assert CsqmiPlanner(refine_only).plan(request).goal_xy == single.goal_xy
    with pytest.raises(ValueError, match="tour stops"):
        PlannerOptions(tour_stops=6)


def test_a_frontier_off_the_candidate_lattice_is_still_explored():
    """With candidates 2 m apart none lies within 1 m of the frontier seen through the door;
    the frontier's own goal is a candidate, so the robot explores instead of refining or
    stopping with the next room unseen."""
    planner, decision = _first_plan(PlannerOptions(candidate_stride=40))
    assert decision.phase == "explore" and decision.threshold == planner.options.min_reward
    assert decision.goal_xy[0] > 3.1  # beyond the dividing wall, in the unseen room
    row, col = ROOM.cell_of_point(*decision.goal_xy)
    assert row % 40 or col % 40  # off the lattice


def test_skeleton_candidates_lie_on_centre_lines_or_frontier_goals_and_still_explore():
    """candidates="skeleton" scores the traversable space's centre lines (and every open
    frontier's goal) instead of the lattice: fewer candidates, none off those, and the robot
    still goes through the door."""
    options = PlannerOptions(candidate_stride=2, candidates="skeleton")
    _, lattice = _first_plan(PlannerOptions(candidate_stride=2))
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    planner = CsqmiPlanner(options)
    planner.observe(_observe(grid, _room_solid(), start))
    request = PlanRequest(grid, start, captures=(start,))
    decision = planner.plan(request)
    assert decision.phase == "explore" and decision.goal_xy[0] > 3.1
    assert 0 < decision.candidate_count < lattice.candidate_count
    ground = robot_ground(grid, start, options)
    allowed = {tuple(cell) for cell in skeleton_cells(ground.traversable, 2).tolist()}
    allowed |= {f[0].goal_cell for f in open_frontiers(grid, ground, request, options)}
    assert {ROOM.cell_of_point(c.x_m, c.y_m) for c in decision.candidates} <= allowed
    with pytest.raises(ValueError, match="candidates must be one of grid, skeleton"):
        PlannerOptions(candidates="voronoi")


def test_team_regions_keep_a_robot_on_its_side_of_a_teammates_goal():
    """The best goal lies nearer the teammate's goal than the robot; with the split the
    robot takes its own side's best while that is worth the given share of the best."""
    grid = AngleGrid(ROOM, 4)
    start, robot, teammate = (1.5, 1.5), (1.0, 1.0), (5.0, 1.5)
    _observe(grid, _room_solid(), start)
    request = PlanRequest(grid, robot, other_goals=(teammate,), captures=(start,))
    decisions = {
        share: CsqmiPlanner(PlannerOptions(team_regions=share)).plan(request)
        for share in (None, 0.0, 0.5, 0.9)
    }
    best = decisions[None]
    assert math.dist(best.goal_xy, robot) > math.dist(best.goal_xy, teammate)
    for share in (0.0, 0.5):
        own = decisions[share]
        assert math.dist(own.goal_xy, robot) <= math.dist(own.goal_xy, teammate)
        assert 0.5 * best.ratio <= own.ratio < best.ratio
    assert decisions[0.9].goal_xy == best.goal_xy  # its own side's best is worth < 0.9


def test_a_goal_the_robot_failed_is_excluded_but_splits_no_region():
    """A failed goal keeps candidates away as a teammate's goal does; no teammate is headed
    there, so team_regions does not give its side of the building away."""
    grid = AngleGrid(ROOM, 4)
    start, robot, failed = (1.5, 1.5), (1.0, 1.0), (5.0, 1.5)
    _observe(grid, _room_solid(), start)
    options = PlannerOptions(team_regions=0.0)
    teammate = CsqmiPlanner(options).plan(
        PlanRequest(grid, robot, other_goals=(failed,), captures=(start,))
    )
    own_failure = CsqmiPlanner(options).plan(
        PlanRequest(grid, robot, captures=(start,), failed_goals=(failed,))
    )
    unsplit = CsqmiPlanner(PlannerOptions()).plan(
        PlanRequest(grid, robot, other_goals=(failed,), captures=(start,))
    )
    assert own_failure.goal_xy == unsplit.goal_xy != teammate.goal_xy
    radius = options.exclusion_radius_m
    assert math.dist(own_failure.goal_xy, failed) > radius


def test_poorly_imaged_walls_lower_the_refine_bar_only_when_the_planner_would_stop(
    lattice_only,
):
    """refine_poor_reward: where no candidate is worth refine_reward, one worth the lower bar
    is taken while the known wall's share under 20 px is at least refine_poor_share; the
    share is asked for only then, and a stop says what it was."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)
    asked = []

    def request(share):
        def poorly_imaged():
            asked.append(share)
            return share

        return PlanRequest(grid, start, captures=(start,), poorly_imaged=poorly_imaged)

    far = dict(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1e9)
    lowered = PlannerOptions(**far, refine_poor_reward=10.0, refine_poor_share=0.2)
    going = CsqmiPlanner(lowered).plan(request(0.25))
    assert going.goal_xy is not None and going.phase == "refine" and going.threshold == 10.0
    stopped = CsqmiPlanner(lowered).plan(request(0.05))
    assert stopped.goal_xy is None
    assert stopped.stop_detail.endswith(" (5.0 % of known wall is under 20 px, < 20 %)")
    assert asked == [0.25, 0.05]
    # Without the option, or with a candidate worth refine_reward, nobody asks.
    off = PlannerOptions(**far, refine_poor_reward=None)
    assert CsqmiPlanner(off).plan(request(0.25)).goal_xy is None
    easy = PlannerOptions(candidate_stride=2, frontier_reach_m=0.0, refine_poor_reward=10.0)
    assert CsqmiPlanner(easy).plan(request(0.25)).goal_xy is not None
    out_of_reach = PlannerOptions(**far, refine_poor_reward=1e8)  # no candidate is worth it
    assert CsqmiPlanner(out_of_reach).plan(request(0.25)).goal_xy is None
    assert asked == [0.25, 0.05]
    with pytest.raises(ValueError, match="refine poor share"):
        PlannerOptions(refine_poor_share=1.5)


def test_the_full_segments_lower_the_bar_further_when_the_count_does_not(lattice_only):
    """refine_full_share: where no candidate is worth refine_reward, nor refine_poor_reward
    by the count, one worth refine_full_reward is taken while the full segments' share under
    20 px is at least refine_full_share. The count is asked first and the full segments only
    if it does not lower the bar; a stop names both shares."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)
    probe = CsqmiPlanner(PlannerOptions(candidate_stride=2, frontier_reach_m=0.0, top_k=100_000))
    rewards = sorted(c.reward for c in probe.plan(PlanRequest(grid, start)).candidates)
    best = rewards[-1]  # the richest refining view: bars are set around it
    asked = []

    def request(count, full):
        def ask(name, share):
            def answer():
                asked.append(name)
                return share

            return answer

        return PlanRequest(
            grid, start, captures=(start,), poorly_imaged=ask("count", count),
            full_poorly_imaged=ask("full", full),
        )  # fmt: skip

    bars = dict(
        candidate_stride=2, frontier_reach_m=0.0, refine_reward=2 * best,
        refine_poor_reward=0.5 * best, refine_poor_share=0.14,
        refine_full_reward=0.25 * best, refine_full_share=0.005,
    )  # fmt: skip
    both = PlannerOptions(**bars)
    by_count = CsqmiPlanner(both).plan(request(0.20, 0.0))
    assert by_count.threshold == 0.5 * best and asked == ["count"]
    asked.clear()
    by_full = CsqmiPlanner(both).plan(request(0.05, 0.01))
    assert by_full.goal_xy is not None and by_full.phase == "refine"
    assert by_full.threshold == 0.25 * best and asked == ["count", "full"]
    asked.clear()
    stopped = CsqmiPlanner(both).plan(request(0.05, 0.001))
    assert stopped.goal_xy is None
    assert stopped.stop_detail.endswith(
        " (5.0 % of known wall is under 20 px, < 14 %)"
        " (0.1 % of the full known wall segments is under 20 px, < 0.5 %)"
    )
    asked.clear()
    # Off by default; and a bar no refining candidate reaches is never asked about.
    off = PlannerOptions(**{**bars, "refine_full_share": None})
    assert CsqmiPlanner(off).plan(request(0.05, 0.01)).goal_xy is None and asked == ["count"]
    asked.clear()
    out_of_reach = PlannerOptions(**{**bars, "refine_full_reward": 1.5 * best})
    assert CsqmiPlanner(out_of_reach).plan(request(0.05, 0.01)).goal_xy is None
    assert asked == ["count"]
    with pytest.raises(ValueError, match="refine full share"):
        PlannerOptions(refine_full_share=2.0)
    with pytest.raises(ValueError, match="refine full reward"):
        PlannerOptions(refine_full_reward=0.0)


def test_counting_the_drive_more_never_takes_a_farther_goal(lattice_only):
    """drive_weight: the mission-time cost counts each second of driving this many times.
    Under each weight the goal is the best reward / cost among the candidates worth a
    panorama, with every candidate's drive the same, and a heavier drive never picks a
    farther goal."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)
    refining = dict(
        candidate_stride=2, frontier_reach_m=0.0, refine_reward=1.0, refine_order="csqmi",
        top_k=100_000,
    )  # fmt: skip
    drive_s, goal_drive_s = None, []
    for weight in (1.0, 2.0, 8.0):
        o = PlannerOptions(**refining, drive_weight=weight)
        decision = CsqmiPlanner(o).plan(PlanRequest(grid, start, captures=(start,)))
        rows = {(c.x_m, c.y_m): c for c in decision.candidates}
        if drive_s is None:
            drive_s = {xy: c.cost - o.capture_s for xy, c in rows.items()}
        assert all(
            c.cost == pytest.approx(weight * drive_s[xy] + o.capture_s) for xy, c in rows.items()
        )
        best = max(
            (c for c in rows.values() if not c.excluded and c.reward >= o.refine_reward),
            key=lambda c: c.reward / c.cost,
        )
        assert decision.goal_xy == (best.x_m, best.y_m)
        goal_drive_s.append(drive_s[decision.goal_xy])
    assert goal_drive_s == sorted(goal_drive_s, reverse=True)
    assert goal_drive_s[-1] < goal_drive_s[0]


def test_refining_by_pixels_takes_the_view_that_lifts_most_wall_per_second(lattice_only):
    """refine_order "pixels": among the refine_pool best refining candidates by reward / cost,
    the one whose view lifts the most poorly imaged known wall per cost; where none lifts any,
    or nobody can tell, the reward / cost best, as with "csqmi"."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)
    asked = []

    def request(gains):
        def wall_gains(xy):
            asked.append(len(xy))
            return None if gains is None else np.array([gains(x, y) for x, y in xy])

        return PlanRequest(grid, start, captures=(start,), wall_gains=wall_gains)

    refining = dict(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1.0, refine_pool=25)
    by_reward = CsqmiPlanner(PlannerOptions(**refining, refine_order="csqmi")).plan(request(None))
    assert by_reward.phase == "refine" and asked == []  # "csqmi" never asks
    pixels = PlannerOptions(**refining, refine_order="pixels")
    for gains in (None, lambda x, y: 0):
        assert CsqmiPlanner(pixels).plan(request(gains)).goal_xy == by_reward.goal_xy
    assert asked == [25, 25]
    # Lifting walls only far from the start: the view nearest the far corner among the pool.
    far_corner = np.array([2.6, 2.6])
    chosen = CsqmiPlanner(pixels).plan(
        request(lambda x, y: 100 - 10 * math.dist((x, y), far_corner))
    )
    pool = sorted(chosen.candidates, key=lambda c: -c.ratio)
    assert chosen.goal_xy != by_reward.goal_xy
    best = max(
        (c for c in pool if not c.excluded),
        key=lambda c: (100 - 10 * math.dist((c.x_m, c.y_m), far_corner)) / c.cost,
    )
    assert chosen.goal_xy == (best.x_m, best.y_m)


def test_a_lift_bar_stops_refining_once_no_pooled_view_lifts_enough(lattice_only):
    """refine_min_lift: with refine_order "pixels", the robot stops, with the numbers, once
    the best lift in the pool is under the bar, however much CSQMI a view is worth; at or
    over the bar it takes the goal it takes without one."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)

    def request(best_lift):
        def wall_gains(xy):
            gains = np.zeros(len(xy), dtype=np.int64)
            gains[len(xy) // 2] = best_lift  # one view in the pool lifts; the others nothing
            return gains

        return PlanRequest(grid, start, captures=(start,), wall_gains=wall_gains)

    refining = dict(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1.0)
    for best_lift in (0, 2):
        stopped = CsqmiPlanner(PlannerOptions(**refining, refine_min_lift=3)).plan(
            request(best_lift)
        )
        assert stopped.goal_xy is None and stopped.termination == LIFTS_LITTLE
        assert stopped.stop_detail == (
            f"the best refining view lifts {best_lift} poorly imaged wall segments < lift bar 3"
        )
        assert stopped.candidates  # the decision record still shows what was scored
    for best_lift in (3, 7):
        barred = CsqmiPlanner(PlannerOptions(**refining, refine_min_lift=3)).plan(
            request(best_lift)
        )
        free = CsqmiPlanner(PlannerOptions(**refining)).plan(request(best_lift))
        assert barred.goal_xy == free.goal_xy is not None and barred.lift == best_lift
    # Without the option a pool that lifts nothing keeps refining by reward / cost.
    assert CsqmiPlanner(PlannerOptions(**refining)).plan(request(0)).goal_xy is not None
    with pytest.raises(ValueError, match="refine min lift"):
        PlannerOptions(refine_min_lift=0)


def test_a_refine_budget_stops_refining_once_spent_and_never_stops_exploring(lattice_only):
    """refine_budget: a refining goal is refused, with the counts, once the team's refining
    panoramas reach the budget times its exploring ones; below it the goal is the one taken
    without a budget. An exploring goal is taken however many panoramas refined."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)

    def plan(counts, budget=0.75, **options):
        request = PlanRequest(grid, start, captures=(start,), panoramas_by_phase=counts)
        return CsqmiPlanner(
            PlannerOptions(candidate_stride=2, refine_budget=budget, **options)
        ).plan(request)

    refining = dict(frontier_reach_m=0.0, refine_reward=1.0)  # every candidate refines
    free = CsqmiPlanner(PlannerOptions(candidate_stride=2, **refining)).plan(
        PlanRequest(grid, start, captures=(start,))
    )
    assert free.phase == "refine"
    for counts in ((4, 3), (4, 5), (0, 0)):
        stopped = plan(counts, **refining)
        assert stopped.goal_xy is None and stopped.termination == REFINE_BUDGET_SPENT
        assert stopped.stop_detail == (
            f"{counts[1]} refining panoramas >= 0.75 x {counts[0]} exploring"
        )
        assert stopped.candidates  # the decision record still shows what was scored
    for counts in ((4, 2), (8, 5), None):  # under the budget, or counts not known
        assert plan(counts, **refining).goal_xy == free.goal_xy
    # Exploring is never held back by it (the room's door is still an open frontier).
    exploring = plan((1, 100))
    assert exploring.phase == "explore" and exploring.goal_xy == plan(None).goal_xy
    with pytest.raises(ValueError, match="refine budget"):
        PlannerOptions(refine_budget=-0.5)
    with pytest.raises(ValueError, match="refine budget share"):
        PlannerOptions(refine_budget_share=1.5)


def test_a_refine_budget_with_a_share_stops_only_a_team_whose_walls_read_well_imaged(
    lattice_only,
):
    """refine_budget_share: a spent budget stops refining only while less than that share
    of the known wall reads under 20 px; at or above it, or with no share known, the
    robot refines on as without a budget."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)
    refining = dict(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1.0)

    def plan(share, ask=True):
        request = PlanRequest(
            grid, start, captures=(start,), panoramas_by_phase=(4, 3),
            poorly_imaged=(lambda: share) if ask else None,
        )  # fmt: skip
        options = PlannerOptions(**refining, refine_budget=0.75, refine_budget_share=0.08)
        return CsqmiPlanner(options).plan(request)

    free = CsqmiPlanner(PlannerOptions(**refining)).plan(
        PlanRequest(grid, start, captures=(start,))
    )
    stopped = plan(0.05)
    assert stopped.goal_xy is None and stopped.termination == REFINE_BUDGET_SPENT
    assert stopped.stop_detail == (
        "3 refining panoramas >= 0.75 x 4 exploring, and 5.0 % of known wall is under 20 px, < 8 %"
    )
    for share, ask in ((0.08, True), (0.3, True), (None, True), (0.05, False)):
        assert plan(share, ask).goal_xy == free.goal_xy is not None


def test_refining_by_pixels_waits_while_a_teammate_explores(lattice_only):
    """While a teammate's goal is at an open frontier the team is still exploring: a refining
    robot keeps CSQMI's order (which counts the unknown space a view maps), and asks for no
    pixels."""
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, _room_solid(), start)
    asked = []

    def wall_gains(xy):
        asked.append(len(xy))
        return np.arange(len(xy))[::-1]  # the pool's last-ranked would win

    options = PlannerOptions(candidate_stride=2, frontier_reach_m=0.0, refine_reward=1.0)
    alone = CsqmiPlanner(options).plan(
        PlanRequest(grid, start, captures=(start,), wall_gains=wall_gains)
    )
    assert alone.lift is not None and asked
    # A teammate at an open frontier's goal: one of the planner's own frontiers.
    from server.explore.ground import open_frontiers, robot_ground

    ground = robot_ground(grid, start, options)
    open_ = open_frontiers(grid, ground, PlanRequest(grid, start), options)
    assert open_
    teammate = (open_[0][1], open_[0][2])
    asked.clear()
    team = CsqmiPlanner(options).plan(
        PlanRequest(grid, start, other_goals=(teammate,), captures=(start,), wall_gains=wall_gains)
    )
    assert asked == [] and team.lift is None and team.phase == "refine"


def test_explore_nearest_counts_only_the_nearest_open_frontiers():
    """Three frontier goals by path cost: 1 m (taken: a panorama was made there), 2 m and
    9 m. Candidates 0.2 m from the 2 m and 9 m goals, and one beside the taken goal."""
    from server.explore.frontier import FrontierGoal

    frontiers = [  # nearest first, as open_frontiers gives them
        (FrontierGoal(2, (0, 0), 1.0), 3.0, 0.0, 20, True),
        (FrontierGoal(1, (0, 0), 2.0), 1.0, 0.0, 20, False),
        (FrontierGoal(0, (0, 0), 9.0), 5.0, 0.0, 20, False),
    ]
    x, y = np.array([1.2, 3.0, 5.2]), np.zeros(3)

    def exploring(**kw):
        return CsqmiPlanner(PlannerOptions(**kw))._exploring(x, y, frontiers).tolist()

    assert exploring() == [True, False, True]
    assert exploring(explore_nearest=1) == [True, False, False]
    assert exploring(explore_nearest=2) == [True, False, True]  # the taken goal never counts
    with pytest.raises(ValueError, match="explore nearest"):
        PlannerOptions(explore_nearest=0)


def test_the_windowed_nearness_test_equals_testing_every_pair():
    """_mark_near skips the points outside an x window; it marks what testing every pair
    marks, with pairs exactly at the radius (inclusive or not) and ties in x."""
    from server.explore.ground import _mark_near

    rng = np.random.default_rng(11)
    grid = np.arange(-3.0, 4.0)  # integer spacing: many pairs exactly 1 m apart
    x = np.concatenate([rng.uniform(-3, 3, 3000), np.repeat(grid, 7)])
    y = np.concatenate([rng.uniform(-3, 3, 3000), np.tile(grid, 7)])
    points = np.concatenate([rng.uniform(-3, 3, (60, 2)), np.stack([grid, grid], axis=1)])
    points[:10, 0] = 0.5  # ties in x
    for radius in (0.0, 0.3, 1.0):
        for inclusive in (False, True):
            d2 = (x[:, None] - points[None, :, 0]) ** 2 + (y[:, None] - points[None, :, 1]) ** 2
            r2 = radius * radius
            expected = ((d2 < r2) | (inclusive & (d2 == r2))).any(axis=1)
            got = np.zeros(len(x), dtype=bool)
            _mark_near(x, y, points, radius, inclusive, got)
            np.testing.assert_array_equal(got, expected)
    for inclusive in (False, True):  # a point exactly 1 m off, in x alone
        at = np.zeros(1, dtype=bool)
        _mark_near(np.zeros(1), np.zeros(1), np.array([[1.0, 0.0]]), 1.0, inclusive, at)
        assert bool(at[0]) == inclusive


def test_a_near_margin_takes_the_cheapest_candidate_within_it():
    """Ratios 3.0, 2.8, 2.5, 2.9 at costs 60, 40, 38, 50 s. Within 10 % of the best (2.7 and
    up) are the first, second and fourth: the second is the cheapest. The third is cheaper
    still but 17 % below the best."""
    from server.explore.planners import _cheapest_within

    ratio = np.array([3.0, 2.8, 2.5, 2.9])
    cost = np.array([60.0, 40.0, 38.0, 50.0])
    every = np.ones(4, dtype=bool)
    assert _cheapest_within(ratio, cost, every, 0, 0.1) == 1
    assert _cheapest_within(ratio, cost, every, 0, 0.2) == 2
    assert _cheapest_within(ratio, cost, every, 0, 0.0) == 0  # no margin: the best
    assert _cheapest_within(ratio, cost, np.array([True, False, True, True]), 0, 0.1) == 3
    tied = np.array([60.0, 50.0, 38.0, 50.0])  # equal costs: the higher ratio
    assert _cheapest_within(ratio, tied, every, 0, 0.1) == 3
    with pytest.raises(ValueError, match="near margin"):
        PlannerOptions(explore_near_margin=1.0)


def test_a_rich_margin_takes_the_cheapest_candidate_nearly_as_rich():
    """Rewards 100, 95, 80, 92 at costs 60, 50, 38, 45 s; the best by reward / cost is the
    third (2.11 per s), the one that explore_near_margin would move from. Anchored on the
    first instead (reward 100): within 10 % are the first, second and fourth, and the
    fourth is the cheapest; the third is cheaper still but 20 % poorer."""
    from server.explore.planners import _cheapest_within

    reward = np.array([100.0, 95.0, 80.0, 92.0])
    cost = np.array([60.0, 50.0, 38.0, 45.0])
    every = np.ones(4, dtype=bool)
    assert _cheapest_within(reward, cost, every, 0, 0.1) == 3
    assert _cheapest_within(reward, cost, every, 0, 0.2) == 2
    assert _cheapest_within(reward, cost, every, 0, 0.0) == 0  # no margin: itself
    assert _cheapest_within(reward, cost, every, 1, 0.03) == 1  # nothing cheaper that rich
    assert _cheapest_within(reward, cost, np.array([True, True, True, False]), 0, 0.1) == 1
    tied = np.array([60.0, 45.0, 38.0, 45.0])  # equal costs: the richer
    assert _cheapest_within(reward, tied, every, 0, 0.1) == 1
    with pytest.raises(ValueError, match="rich margin"):
        PlannerOptions(explore_rich_margin=1.0)


def test_the_soonest_order_takes_the_views_value_soonest():
    """Three views on a corridor, hand-worked in seconds (36 s a capture, 2 s a metre):
    reaching them takes 47, 39 and 45 s, the legs between them 50 (0-1), 56 (0-2) and
    42 s (1-2). Worth 100, 30 and 30, the richest goes first (0, 1, 2 ends its captures
    at 47, 97 and 139 s: 11780, the least of the six orders); worth the same, the nearest
    does (1, 2, 0 at 39, 81 and 137 s: 12850 against 14150 for 0, 1, 2)."""
    from server.explore.planners import _soonest_order

    first = np.array([47.0, 39.0, 45.0])
    leg = np.array([[36.0, 50.0, 56.0], [50.0, 36.0, 42.0], [56.0, 42.0, 36.0]])
    assert _soonest_order(np.array([100.0, 30.0, 30.0]), first, leg) == (0, 1, 2)
    assert _soonest_order(np.full(3, 50.0), first, leg) == (1, 2, 0)

    def total(order, value, first, leg):
        ends = np.cumsum([first[order[0]]] + [leg[a, b] for a, b in pairwise(order)])
        return float(np.dot(value[list(order)], ends))

    # Against every order, each summed by hand, on random instances.
    rng = np.random.default_rng(5)
    for _ in range(30):
        k = int(rng.integers(1, 6))
        value, first = rng.uniform(1, 100, k), rng.uniform(36, 80, k)
        leg = rng.uniform(36, 80, (k, k))
        order = _soonest_order(value, first, leg)
        assert sorted(order) == list(range(k))
        least = min(total(other, value, first, leg) for other in permutations(range(k)))
        assert total(order, value, first, leg) <= least + 1e-9


def test_exploring_in_order_goes_first_where_the_views_are_taken_soonest():
    """A corridor of 41 cells at 0.25 m, the robot at cell 18; exploring views at cells 40
    (the best by reward / cost), 12 and 0, and one at cell 38 that lies within two
    frontier reaches of cell 40 and so is not a view of its own. The times are those of
    the test above: the richest view first when it is worth most, the nearest when all are
    worth the same."""
    from types import SimpleNamespace

    from server.explore.planners import _first_in_order

    def first(ground, cells, value, score, pool, best, g, o, count):
        return _first_in_order(
            ground, cells, value, score, pool, best, g, replace(o, explore_order=count)
        )[0]

    g = GridGeometry(0.0, 0.0, 0.25, 1, 41)
    ground = SimpleNamespace(
        traversable=np.ones((1, 41), dtype=bool), costs=np.abs(np.arange(41) - 18)[None] * 0.25
    )
    cells = np.array([[0, 40], [0, 12], [0, 0], [0, 38]])
    score = np.array([3.0, 2.0, 1.0, 2.5])
    every = np.ones(4, dtype=bool)
    o = PlannerOptions(explore_order=3)
    rich = np.array([100.0, 30.0, 30.0, 90.0])
    same = np.array([50.0, 50.0, 50.0, 50.0])
    assert first(ground, cells, rich, score, every, 0, g, o, 3) == 0
    assert first(ground, cells, same, score, every, 0, g, o, 3) == 1
    # Two views (cells 40 and 12): 47 + 97 s against 39 + 89 s, so the nearer when equal.
    assert first(ground, cells, same, score, every, 0, g, o, 2) == 1
    assert first(ground, cells, rich, score, every, 0, g, o, 2) == 0
    # One view, or none other in the pool: the best as it is.
    assert first(ground, cells, same, score, every, 0, g, o, 1) == 0
    alone = np.array([True, False, False, True])
    assert first(ground, cells, same, score, alone, 0, g, o, 3) == 0
    # Cell 12 out of the pool: 0 then 2 ends at 47 and 103 s, 2 then 0 at 45 and 101 s.
    no_12 = np.array([True, False, True, True])
    assert first(ground, cells, same, score, no_12, 0, g, o, 3) == 2
    # The shortest drive ignores the reward: 12, 0, 40 (1.5 + 3 + 10 m) and 0, 12, 40
    # (4.5 + 3 + 7 m) are the shortest, and the first of them in order goes to cell 12.
    by_drive = PlannerOptions(explore_order_by="drive")
    assert first(ground, cells, rich, score, every, 0, g, by_drive, 3) == 1
    # The decision says why, when the best is not first, and says nothing when it is.
    assert _first_in_order(ground, cells, rich, score, every, 0, g, o)[1] is None
    assert _first_in_order(ground, cells, same, score, every, 0, g, o)[1] == (
        "first of the last 3 exploring views in the order that takes their reward soonest; "
        "the best by reward / cost, at (10.1, 0.1) m, is view 3"
    )
    assert _first_in_order(
        ground, cells, rich, score, every, 0, g, replace(by_drive, explore_order=3)
    )[1].startswith("first of the last 3 exploring views in the shortest drive through them;")
    # Reward, then drive: the shortest drive only once the views are the pool's last. Two
    # views (cells 40 and 12) leave cell 0, so the richest goes first, by reward; three
    # are the last, so cell 12 goes first, as in the shortest drive.
    then_drive = PlannerOptions(explore_order_by="reward-then-drive")
    assert first(ground, cells, rich, score, every, 0, g, then_drive, 2) == 0
    assert first(ground, cells, same, score, every, 0, g, then_drive, 2) == 1  # by reward
    assert first(ground, cells, rich, score, every, 0, g, then_drive, 3) == 1
    assert _first_in_order(
        ground, cells, same, score, every, 0, g, replace(then_drive, explore_order=2)
    )[1].startswith("first of 2 exploring views in the order that takes their reward soonest;")
    with pytest.raises(ValueError, match="must be one of reward, drive, reward-then-drive"):
        PlannerOptions(explore_order_by="nearest")


def test_the_shortest_drive_is_the_least_open_path():
    """The corridor's drives in metres: 5.5, 1.5 and 4.5 to the views, legs of 7, 10 and 3;
    and on random instances, no order of the views drives less."""
    from server.explore.planners import _shortest_drive

    first = np.array([5.5, 1.5, 4.5])
    leg = np.array([[0.0, 7.0, 10.0], [7.0, 0.0, 3.0], [10.0, 3.0, 0.0]])
    assert _shortest_drive(first, leg) == (1, 2, 0)
    rng = np.random.default_rng(8)
    for _ in range(30):
        k = int(rng.integers(1, 6))
        first, leg = rng.uniform(0, 10, k), rng.uniform(0, 10, (k, k))

        def drive(order, first=first, leg=leg):
            return first[order[0]] + sum(leg[a, b] for a, b in pairwise(order))

        order = _shortest_drive(first, leg)
        assert sorted(order) == list(range(k))
        assert drive(order) <= min(drive(other) for other in permutations(range(k))) + 1e-9


def test_leaving_the_nearest_frontier_costs_the_drive_back_to_it():
    """A corridor of 41 cells at 0.25 m, the robot at cell 20. The nearest open frontier's
    goal is 1 m to the left (cell 16), another 5 m to the right (cell 40). The candidate at
    cell 40 adds its path back to cell 16 (6 m) less the robot's (1 m): 5 m, or 10 s at
    0.5 m/s, times leave_weight."""
    from types import SimpleNamespace

    from server.explore.frontier import FrontierGoal
    from server.explore.planners import _left_behind

    g = GridGeometry(0.0, 0.0, 0.25, 1, 41)
    traversable = np.ones((1, 41), dtype=bool)
    costs = np.abs(np.arange(41) - 20)[None, :] * 0.25
    ground = SimpleNamespace(traversable=traversable, costs=costs)
    cells = np.array([[0, 16], [0, 24], [0, 40]])
    x, _ = g.world_from_cell(cells[:, 0], cells[:, 1])
    frontiers = [  # nearest first: x of cells 16 and 40
        (FrontierGoal(0, (0, 16), 1.0), float(x[0]), 0.125, 5, False),
        (FrontierGoal(1, (0, 40), 5.0), float(x[2]), 0.125, 50, False),
    ]
    ratio = np.array([1.0, 0.5, 3.0])  # the far candidate is the best by reward / cost
    candidates = np.ones(3, dtype=bool)
    options = PlannerOptions(leave_weight=2.0)
    extra = _left_behind(ground, cells, ratio, candidates, frontiers, g, options)
    np.testing.assert_allclose(extra, [0.0, 2.0 * 1.0 / 0.5, 2.0 * 5.0 / 0.5])

    # The nearest frontier taken by a teammate: the one at cell 40 is the nearest open one;
    # cell 16 lies 6 m from it against the robot's 5 m, cell 24 nearer to it than the robot.
    taken = [(frontiers[0][0], *frontiers[0][1:4], True), frontiers[1]]
    extra = _left_behind(ground, cells, ratio, candidates, taken, g, options)
    np.testing.assert_allclose(extra, [2.0 * (6.0 - 5.0) / 0.5, 0.0, 0.0])
    # No candidate near the nearest frontier: nothing is counted.
    none_near = _left_behind(
        ground, cells, ratio, np.array([False, True, True]), frontiers, g, options
    )
    np.testing.assert_array_equal(none_near, 0.0)
    # Under the paper's path cost the extra drive is in metres.
    by_path = PlannerOptions(leave_weight=2.0, cost="path")
    extra = _left_behind(ground, cells, ratio, candidates, frontiers, g, by_path)
    np.testing.assert_allclose(extra, [0.0, 2.0 * 1.0, 2.0 * 5.0])
    with pytest.raises(ValueError, match="leave weight"):
        PlannerOptions(leave_weight=-1.0)


def test_explore_views_adds_a_share_of_what_the_layers_add_to_an_exploring_pose():
    """explore_views: an exploring candidate's reward is its collapsed CSQMI plus the share
    of its reward on the opaque layers above that; refining candidates keep the layers'."""
    solid = _room_solid()
    grid = AngleGrid(ROOM, 4)
    start = (1.5, 1.5)
    _observe(grid, solid, start)
    planner = CsqmiPlanner(PlannerOptions(explore_views=0.5))
    cells = candidate_cells(robot_ground(grid, start, planner.options).traversable, 2)
    exploring = np.arange(len(cells)) % 3 != 0
    reward = planner._rewards(grid, cells, exploring)
    options = PlannerOptions()

    def surface():  # one per view: a surface caches its rewards per cell
        return RewardSurface.for_grid(ROOM, options.beams, options.model)

    collapsed = surface().evaluate(grid.max_probability()[None], cells)
    layered = surface().evaluate(grid.opaque_probabilities(), cells)
    assert (layered[exploring] > collapsed[exploring] + 1.0).sum() > 10  # walls seen one way
    expected = np.where(exploring, collapsed + 0.5 * np.maximum(layered - collapsed, 0), layered)
    np.testing.assert_allclose(reward, expected, rtol=1e-9)
    with pytest.raises(ValueError, match="explore views"):
        PlannerOptions(explore_views=-0.1)


def test_a_refine_drive_weight_divides_the_lift_by_a_cost_that_counts_the_drive_more():
    """Two pooled views: the near one lifts 10 segments after 4 s of driving (40 s with the
    capture), the far one 16 after 24 s (60 s). Per second of mission time the far one
    wins (0.267 against 0.250); counting each second of driving 3 times, the near one
    (10 / 48 = 0.208 against 16 / 108 = 0.148)."""
    from types import SimpleNamespace

    x, y = np.array([0.0, 5.0]), np.zeros(2)
    cost = np.array([40.0, 60.0])  # seconds: 36 s of capture plus 4 s / 24 s of driving
    request = SimpleNamespace(wall_gains=lambda xy: np.array([10, 16]))
    ranked, exploring = np.array([0, 1]), np.zeros(2, dtype=bool)

    def choose(**kw):
        planner = CsqmiPlanner(PlannerOptions(**kw))
        return planner._most_lifting(request, x, y, cost, exploring, ranked, 0)

    assert choose() == (1, 16)
    assert choose(refine_drive_weight=1.0) == (1, 16)
    assert choose(refine_drive_weight=3.0) == (0, 10)
    assert choose(refine_drive_weight=3.0, drive_weight=3.0) == (1, 16)  # already counted so
    with pytest.raises(ValueError, match="refine drive weight"):
        PlannerOptions(refine_drive_weight=-1.0)


def test_an_ordered_explorer_with_one_frontier_takes_the_best_view():
    """explore_order in the two-room fixture: after the first panorama only the door's
    frontier is open, so there is one exploring view to order and the goal is the best by
    reward / cost, with no order note, for either order (a reordered goal is checked in a
    whole mission: tests/missions/test_explore_order.py); more than 6 views is refused."""
    _, single = _first_plan(PlannerOptions(candidate_stride=2))
    for by in ("reward", "drive"):
        _, ordered = _first_plan(
            PlannerOptions(candidate_stride=2, explore_order=3, explore_order_by=by)
        )
        assert single.phase == ordered.phase == "explore"
        assert ordered.goal_xy == single.goal_xy and ordered.ratio == single.ratio
        assert ordered.reward >= planner_spec("angle").options().min_reward
        assert ordered.order_detail is None and single.order_detail is None
        assert ordered.to_dict()["order_detail"] is None
    _, one = _first_plan(PlannerOptions(candidate_stride=2, explore_order=1))
    assert one.goal_xy == single.goal_xy
    with pytest.raises(ValueError, match="explore order"):
        PlannerOptions(explore_order=7)
