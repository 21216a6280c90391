"""Joint goal assignment (missions.core): the auction against a brute-force auction, budgets,
and one robot planning exactly as with greedy exclusion."""

from __future__ import annotations

import math

import pytest

from server.explore.decision import PlanRequest
from server.missions.core import AUCTION, BUDGET_REACHED, GREEDY, MissionCore, Phase
from server.missions.simulation import SimOptions, SimulatedMission
from server.robots.camera import Camera
from server.robots.sensing import SimulatedSensor
from server.worlds.starts import team_starts
from server.worlds.world import load_world


def core_after_first_captures(world, robots: int, assignment: str, max_panoramas=None):
    """A core whose robots have each taken their first panorama where they stand."""
    starts = team_starts(world, world.starts, robots)
    options = SimOptions(robots=robots).planner_options
    core = MissionCore.for_team(
        world.geometry,
        "angle",
        [(str(i), x, y, 0.0) for i, (x, y) in enumerate(starts)],
        options,
        max_panoramas,
        assignment=assignment,
    )
    sensor = SimulatedSensor(world, Camera(), None, options.beams)
    for i, (x, y) in enumerate(starts):
        assert core.assign(i).goal_xy == (x, y)  # the first capture, where it stands
        obs = sensor.observe(x, y, 0.0)
        core.record_capture(i, (x, y, 0.0), obs.angles_rad, obs.ranges_m, options.model.z_max_m)
    return core


def brute_force_auction(core: MissionCore, robots) -> dict[int, tuple[float, float] | None]:
    """Every round, every robot left plans again; the best ratio wins (ties: lowest index)."""
    won: dict[int, tuple[float, float] | None] = {}
    captures = tuple((c.x, c.y) for c in core.captures)
    left = list(robots)
    while left:
        goals = tuple(g for g in won.values() if g is not None)
        bids = {}
        for i in left:
            r = core.robots[i]
            bids[i] = core.planner.plan(PlanRequest(core.grid, (r.x, r.y), goals, captures, i))
        i = max(left, key=lambda k: (bids[k].goal_xy is not None, bids[k].ratio, -k))
        won[i] = bids[i].goal_xy
        left.remove(i)
    return won


def test_the_auction_equals_a_brute_force_auction_and_spreads_the_goals():
    world = load_world("office")
    core = core_after_first_captures(world, 6, AUCTION)
    expected = brute_force_auction(core, range(6))
    assignments = core.assign_team(range(6))
    got = {a.robot: a.goal_xy for a in assignments}
    assert got == expected
    goals = [g for g in got.values() if g is not None]
    assert len(goals) >= 2
    radius = core.options.exclusion_radius_m
    for a, ga in enumerate(goals):
        for gb in goals[a + 1 :]:
            assert math.dist(ga, gb) > radius
    assert all(core.robots[i].phase is Phase.DRIVING for i, g in got.items() if g is not None)
    assert len(core.decisions) == 6  # one kept record per robot, not one per bid


def test_greedy_gives_goals_in_order_each_excluding_the_ones_before():
    world = load_world("office")
    core = core_after_first_captures(world, 4, GREEDY)
    captures = tuple((c.x, c.y) for c in core.captures)
    assignments = core.assign_team(range(4))
    given = []
    for a in assignments:
        r = core.robots[a.robot]
        request = PlanRequest(core.grid, (r.x, r.y), tuple(given), captures, a.robot)
        assert core.planner.plan(request).goal_xy == a.goal_xy
        given.append(a.goal_xy)


def test_the_budget_holds_bidders_once_the_slots_are_given():
    world = load_world("office")
    core = core_after_first_captures(world, 4, AUCTION, max_panoramas=6)
    assignments = core.assign_team(range(4))
    assert sum(a.go for a in assignments) == 2  # 4 captures + 2 in flight fill the budget
    held = [a for a in assignments if not a.go]
    assert [a.hold_reason for a in held] == [BUDGET_REACHED, BUDGET_REACHED]
    assert all(core.robots[a.robot].phase is Phase.IDLE for a in held)


def test_one_robot_plans_the_same_goals_either_way():
    world = load_world("lab")
    runs = [
        SimulatedMission(world, SimOptions(max_panoramas=5, assignment=a)).run()
        for a in (GREEDY, AUCTION)
    ]
    greedy, auction = ([(c.x, c.y) for c in r.captures] for r in runs)
    assert greedy == auction and len(greedy) >= 3  # the lab is all seen in 4


def test_an_unknown_assignment_is_named():
    world = load_world("lab")
    with pytest.raises(ValueError, match="unknown assignment 'lottery': one of greedy, auction"):
        MissionCore.for_team(world.geometry, "angle", [("a", -2.0, 0.0, 0.0)], assignment="lottery")
