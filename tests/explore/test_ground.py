"""The ground helpers: the box-filtered nearness test against the plain loop it replaces."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from rooms import ROOM, observe, room_solid

from server.explore.ground import near_any

coords = st.floats(-3, 3, allow_nan=False, width=64)


@settings(deadline=None, max_examples=300)
@given(
    st.integers(0, 30).flatmap(lambda n: arrays(np.float64, (n, 2), elements=coords)),
    st.integers(0, 6).flatmap(lambda k: arrays(np.float64, (k, 2), elements=coords)),
    st.sampled_from([0.0, 0.05, 0.5, 1.0, 1.5]),
)
def test_near_any_equals_the_loop_over_points(xy, points, radius):
    expected = np.zeros(len(xy), dtype=bool)
    for px, py in points:
        expected |= np.hypot(xy[:, 0] - px, xy[:, 1] - py) <= radius
    np.testing.assert_array_equal(near_any(xy[:, 0], xy[:, 1], points, radius), expected)


def test_near_any_on_a_grid_of_cell_centres_includes_the_rim():
    # Points exactly radius away (a 3-4-5 triangle) count as near, as np.hypot says.
    x = np.array([0.0, 3.0, 3.0, 3.0001])
    y = np.array([0.0, 4.0, 0.0, 4.0])
    np.testing.assert_array_equal(
        near_any(x, y, np.array([[0.0, 0.0]]), 5.0), [True, True, True, False]
    )


def _room_after_one_panorama():
    """The two-room world (tests/rooms.py), seen once from (1.5, 1.5) by a full scan."""
    from server.explore.grid import AngleGrid
    from server.robots.camera import SCAN_BEAMS

    grid = AngleGrid(ROOM, 4)
    observe(grid, room_solid(), (1.5, 1.5), 2 * np.pi * np.arange(SCAN_BEAMS) / SCAN_BEAMS)
    return grid


def test_a_frontier_goal_beside_an_earlier_panorama_moves_off_it():
    """A panorama at a frontier's goal that leaves the frontier there moves the goal to the
    nearest reachable cell to the group's centroid no panorama lies within 1 m of (brute
    force over every cell); with no panorama near, the goal is the centroid's nearest."""
    from server.explore.decision import PlannerOptions, PlanRequest
    from server.explore.ground import open_frontiers, robot_ground

    grid = _room_after_one_panorama()
    o = PlannerOptions()
    start = (1.5, 1.5)
    ground = robot_ground(grid, start, o)
    before = open_frontiers(grid, ground, PlanRequest(grid, start, captures=(start,)), o)
    assert before and not any(taken for *_, taken in before)
    goal, x, y, _, _ = before[0]
    captures = (start, (x, y))
    after = open_frontiers(grid, ground, PlanRequest(grid, start, captures=captures), o)
    moved = next(f for f in after if f[0].group_index == goal.group_index)
    assert moved[0].goal_cell != goal.goal_cell and not moved[4]
    g = grid.geometry
    rows, cols = np.nonzero(ground.traversable & np.isfinite(ground.costs))
    wx, wy = g.world_from_cell(rows, cols)
    clear = np.ones(len(rows), dtype=bool)
    for cx, cy in captures:
        clear &= (wx - cx) ** 2 + (wy - cy) ** 2 >= o.capture_spacing_m**2
    from server.explore.frontier import frontier_groups

    centre = frontier_groups(ground.collapsed, o.frontier_min_size)[goal.group_index].centroid_rc
    d2 = (rows - centre[0]) ** 2 + (cols - centre[1]) ** 2
    d2[~clear | (d2 > (o.snap_radius_m / g.resolution_m) ** 2)] = np.inf
    best = np.flatnonzero(d2 == d2.min())
    expected = min((int(rows[k]), int(cols[k])) for k in best)  # ties to the smallest (row, col)
    assert moved[0].goal_cell == expected
    assert moved[0].cost_m == ground.costs[expected]


def test_a_robot_in_a_pocket_plans_at_half_its_clearance():
    """A 2 x 2 m room opens on a 4 x 2 m one through a 0.3 m gap: at 0.2 m clearance the
    robot's ground is the small room alone, under a 1 m disc of capture spacing, so it plans
    at 0.1 m and reaches the other room; in the large room nothing changes."""
    from server.explore.decision import PlannerOptions
    from server.explore.geometry import GridGeometry
    from server.explore.grid import AngleGrid
    from server.explore.ground import MapViews, _ground_at, robot_ground

    geometry = GridGeometry(0.0, 0.0, 0.05, 40, 120)
    grid = AngleGrid(geometry, 4)
    grid.log_odds[:] = -2.0  # all free
    grid.log_odds[0, :, 40:42] = 2.0  # a wall between the rooms...
    grid.log_odds[0, 18:24, 40:42] = -2.0  # ...with a 0.3 m gap
    o = PlannerOptions()
    inside = robot_ground(grid, (1.0, 1.0), o)
    views = MapViews(grid.collapsed())
    strict = _ground_at(grid, views, (1.0, 1.0), o, o.robot_radius_m)
    assert not np.isfinite(strict.costs[20, 60])  # at full clearance: stuck
    assert np.isfinite(strict.costs).sum() < np.pi * 20**2
    assert np.isfinite(inside.costs[20, 60])  # at half: through the gap
    area = np.isfinite(strict.costs).sum() * 0.05**2
    assert inside.note == (
        f"in a pocket of {area:.1f} m2 at 0.2 m clearance, too small for another panorama, "
        "so it plans at half that"
    )
    np.testing.assert_array_equal(
        inside.traversable, _ground_at(grid, views, (1.0, 1.0), o, 0.1).traversable
    )
    outside = robot_ground(grid, (4.0, 1.0), o)
    np.testing.assert_array_equal(
        outside.costs, _ground_at(grid, views, (4.0, 1.0), o, o.robot_radius_m).costs
    )
    assert outside.note is None


@settings(deadline=None, max_examples=200)
@given(
    arrays(np.bool_, (12, 15)),
    st.integers(0, 10).flatmap(lambda n: arrays(np.int64, (n, 2), elements=st.integers(-3, 17))),
    st.integers(0, 4),
)
def test_cut_off_equals_a_search_of_the_window(finite, cells, window):
    from server.explore.ground import _cut_off

    costs = np.where(finite, 1.0, np.inf)
    expected = []
    for r, c in cells:
        inside = 0 <= r < 12 and 0 <= c < 15
        near = finite[max(0, r - window) : r + window + 1, max(0, c - window) : c + window + 1]
        expected.append(not (inside and near.any()))
    np.testing.assert_array_equal(_cut_off(costs, cells, window), np.array(expected, bool))


def _trap(team_capture_in_far_room: bool):
    """A walled 3 x 2 m room, every cell known, opens through a 0.3 m gap on a room whose
    far end, beyond the range from the first room, is unknown; the robot stands in the first
    room, larger than a pocket."""
    from server.explore.decision import PlanRequest
    from server.explore.geometry import GridGeometry
    from server.explore.grid import AngleGrid

    grid = AngleGrid(GridGeometry(0.0, 0.0, 0.05, 44, 180), 4)
    grid.log_odds[:] = 5.0
    grid.log_odds[:, 2:42, 2:62] = -5.0  # the room...
    grid.log_odds[:, 2:42, 64:178] = -5.0  # ...and the next one, beyond a wall...
    grid.log_odds[:, 20:26, 62:64] = -5.0  # ...with a gap
    grid.log_odds[:, 2:42, 152:178] = 0.0  # the far end, unknown
    captures = [(1.5, 1.1)] + ([(4.5, 1.1)] if team_capture_in_far_room else [])
    return PlanRequest(grid, (1.5, 1.1), (), tuple(captures), 0)


def test_a_robot_the_map_closed_in_with_nothing_left_plans_its_way_out():
    """With a team panorama beyond the gap, the robot that would stop plans at half its
    clearance, for a goal outside its room only; with none, the gap proves nothing and it
    stops. At the full clearance the gap is shut and the room is no pocket (6 m2)."""
    from server.explore.decision import PlannerOptions
    from server.explore.ground import ground_out_of_trap, robot_ground
    from server.explore.planners import CsqmiPlanner, FrontierPlanner

    o = PlannerOptions()
    shut = _trap(True)
    ground = robot_ground(shut.grid, shut.robot_xy, o)
    assert np.isfinite(ground.costs).sum() * 0.05**2 > 3.5
    assert not np.isfinite(ground.costs[:, 64:]).any()
    out = ground_out_of_trap(shut.grid, ground, shut, o)
    assert out is not None
    assert not np.isfinite(out.costs[:, :62]).any()  # no goal inside the room it is in
    assert np.isfinite(out.costs[22, 100])
    for planner in (CsqmiPlanner(o), FrontierPlanner(o)):
        escape = planner.plan(shut)
        assert escape.goal_xy is not None and escape.goal_xy[0] > 3.2, planner.name
        assert escape.ground_detail == (
            "cut off at 0.2 m clearance from 1 of the team's panorama places, so it plans at "
            "half that, for a goal clear at the full one beyond the ground it had"
        )
        assert escape.to_dict()["ground_detail"] == escape.ground_detail
        alone = planner.plan(_trap(False))
        assert alone.goal_xy is None and alone.ground_detail is None, planner.name
    assert ground_out_of_trap(_trap(False).grid, ground, _trap(False), o) is None


def _speckled(robot_xy=(1.5, 1.5)):
    """A known 3 x 3 m room beside an unknown 3 x 3 m one, the robot in the first amid
    speckle: occupied cells on a lattice 0.3 m apart in rows and 0.2 m in columns, within
    0.9 m of it. Every cell within start_snap_m of the robot is then nearer than 0.2 m to a
    speckle; the rows halfway between the lattice's are 0.15 m from it."""
    from server.explore.decision import PlanRequest
    from server.explore.geometry import GridGeometry
    from server.explore.grid import AngleGrid

    grid = AngleGrid(GridGeometry(0.0, 0.0, 0.05, 60, 120), 4)
    grid.log_odds[:] = -5.0
    grid.log_odds[:, :, 60:] = 0.0  # the far room, unknown
    row, col = grid.geometry.cell_of_point(*robot_xy)
    for r in range(row - 15, row + 16, 6):
        for c in range(col - 16, col + 17, 4):
            grid.log_odds[:, r, c] = 5.0
    return PlanRequest(grid, robot_xy, (), (robot_xy,), 0), (row, col)


def test_a_robot_shut_in_where_it_stands_plans_from_its_cell_at_half_its_clearance():
    """Speckle round the robot leaves no cell within 0.5 m of it at the full clearance, which
    blocked it for good; it now plans from its own cell at half the clearance, for goals at
    the full clearance only, and both planners send it on. Where half the clearance leaves it
    no ground either, it is blocked."""
    from server.explore.decision import ROBOT_BLOCKED, PlannerOptions
    from server.explore.ground import MapViews, _ground_at, robot_ground
    from server.explore.planners import CsqmiPlanner, FrontierPlanner

    o = PlannerOptions()
    request, cell = _speckled()
    grid = request.grid
    strict = _ground_at(grid, MapViews(grid.collapsed()), request.robot_xy, o, o.robot_radius_m)
    assert strict.start is None
    ground = robot_ground(grid, request.robot_xy, o)
    assert ground.start == cell
    reached = np.isfinite(ground.costs)
    assert reached[30, 55]  # beyond the speckle, at the full clearance
    np.testing.assert_array_equal(reached & ~strict.traversable, False)
    assert ground.note == (
        "shut in where it stands: no cell within 0.5 m is clear at 0.2 m clearance, so it "
        "plans at half that, for a goal clear at the full one"
    )
    for planner in (CsqmiPlanner(o), FrontierPlanner(o)):
        decision = planner.plan(request)
        assert decision.goal_xy is not None, (planner.name, decision.stop_reason)
        goal = grid.geometry.cell_of_point(*decision.goal_xy)
        assert strict.traversable[goal], planner.name
        assert decision.ground_detail == ground.note, planner.name

    r, c = cell
    grid.log_odds[:, r - 14 : r + 15, c - 14 : c + 15] = 5.0  # 0.7 m of wall all round it
    for planner in (CsqmiPlanner(o), FrontierPlanner(o)):
        assert planner.plan(request).stop_reason == ROBOT_BLOCKED, planner.name


def test_a_team_panorama_beyond_a_gap_too_narrow_at_half_the_clearance_proves_nothing():
    """A 0.15 m gap is shut at half the clearance too: the robot stays on the ground it has."""
    from server.explore.decision import PlannerOptions
    from server.explore.ground import (
        MapViews,
        _cut_off,
        _ground_at,
        ground_out_of_trap,
        robot_ground,
    )

    o = PlannerOptions()
    shut = _trap(True)
    shut.grid.log_odds[:, 20:26, 62:64] = 5.0
    shut.grid.log_odds[:, 22:25, 62:64] = -5.0
    ground = robot_ground(shut.grid, shut.robot_xy, o)
    half = _ground_at(shut.grid, MapViews(shut.grid.collapsed()), shut.robot_xy, o, 0.1)
    beyond = np.array([shut.grid.geometry.cell_of_point(4.5, 1.1)], dtype=np.int64)
    assert _cut_off(half.costs, beyond, 10).all()
    assert ground_out_of_trap(shut.grid, ground, shut, o) is None


def test_robots_planned_on_one_map_share_its_views_and_a_changed_map_gets_its_own():
    """The views a planner keeps are the map's as it is: a second robot on the same map
    reuses them, and once the map changes the planner decides as a new planner would."""
    from dataclasses import replace

    from server.explore.planners import FrontierPlanner

    request = _trap(True)
    planner = FrontierPlanner()
    out = planner.plan(request)
    views = planner._views
    assert out.goal_xy is not None and out.goal_xy[0] > 3.2  # out through the gap
    planner.plan(replace(request, robot_xy=(2.0, 1.5), robot=1))
    assert planner._views is views
    request.grid.log_odds[:, 20:26, 62:64] = 5.0  # the gap closes
    after = planner.plan(request)
    assert planner._views is not views
    fresh = FrontierPlanner().plan(request)
    assert after.goal_xy is None and fresh.goal_xy is None
    assert (after.stop_reason, after.candidates) == (fresh.stop_reason, fresh.candidates)
