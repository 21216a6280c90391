"""Simulated missions: sharing patches and goals (SPEC 1.4), budgets, safety, coverage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from server.explore.decision import REFINE_BUDGET_SPENT
from server.explore.geometry import FREE
from server.explore.grid import AngleGrid
from server.explore.patches import deserialize_patch
from server.explore.registry import planner_spec
from server.missions.core import BUDGET_REACHED
from server.missions.outputs import run_metrics
from server.missions.simulation import SimOptions, SimulatedMission
from server.robots.camera import SCAN_BEAMS
from server.robots.sensing import SimulatedSensor
from server.worlds.starts import traversable_of
from server.worlds.world import load_world

LAB_STARTS = ((-2.0, 0.0), (-2.0, 1.5))


class Recorder:
    """A mission with every plan call and every broadcast payload recorded, in order."""

    def __init__(self, mission: SimulatedMission):
        self.mission = mission
        self.plans: list[tuple[object, object]] = []  # (PlanRequest, Decision)
        self.payloads: list[bytes] = []
        planner = mission.core.planner  # the team's one planner
        planner.plan = self._wrap(planner.plan)
        broadcast = mission._broadcast

        def record(payload: bytes) -> None:
            self.payloads.append(payload)
            broadcast(payload)

        mission._broadcast = record

    def _wrap(self, plan):
        def recorded(request):
            decision = plan(request)
            self.plans.append((request, decision))
            return decision

        return recorded


@pytest.fixture(scope="module")
def lab_pair():
    """The paper's lab with its two robots, exact scans, an 8-panorama budget, and the
    paper's eq. 8 planner, whose short hops keep each robot on its own side of the lab (the
    default planner's robots each see nearly all of a 5 x 5 m room by themselves)."""
    world = load_world("lab")
    mission = SimulatedMission(world, SimOptions(planner="paper", robots=2, max_panoramas=8))
    recorder = Recorder(mission)
    result = mission.run()
    return world, recorder, result


def test_lab_pair_starts_at_the_papers_starts_and_both_robots_capture(lab_pair):
    world, _, result = lab_pair
    assert world.starts[:2] == LAB_STARTS
    assert [tuple(s) for s in result.starts] == list(LAB_STARTS)
    assert {c.robot for c in result.captures} == {0, 1}
    assert len(result.captures) == 8
    assert result.termination == BUDGET_REACHED


def test_patches_and_goals_are_broadcast_and_counted(lab_pair):
    _, recorder, result = lab_pair
    goals = [d for _, d in recorder.plans if d.goal_xy is not None]
    assert result.bytes_shared > 0
    assert result.messages > 0
    # One patch per panorama and one message per new goal, and nothing else.
    assert result.messages == len(result.captures) + len(goals) == len(recorder.payloads)
    assert result.bytes_shared == sum(len(p) for p in recorder.payloads)
    goal_messages = [json.loads(p) for p in recorder.payloads if not p.startswith(b"VPT2")]
    assert [(m["robot"], tuple(m["goal"])) for m in goal_messages] == [
        (d.robot, d.goal_xy) for d in goals
    ]
    # The paper's claim: kilobytes per robot-hour, not megabytes per second.
    assert run_metrics(result)["bytes_per_robot_hour"] < 1e6


def test_the_broadcast_patches_alone_rebuild_the_team_map(lab_pair):
    world, recorder, result = lab_pair
    rebuilt = AngleGrid(world.geometry, result.team_grid.layers)
    patches = [p for p in recorder.payloads if p.startswith(b"VPT2")]
    assert len(patches) == len(result.captures)
    for payload in patches:
        rebuilt.apply(deserialize_patch(payload))
    np.testing.assert_array_equal(rebuilt.log_odds, result.team_grid.log_odds)


def test_every_robot_grid_equals_the_team_grid(lab_pair):
    """Every robot merges every patch in capture order, as the team grid does, so the
    log-odds agree exactly, clamping included (not only up to clamping order)."""
    _, _, result = lab_pair
    for robot in result.robots:
        np.testing.assert_array_equal(robot.grid.log_odds, result.team_grid.log_odds)


def test_each_robot_knows_free_space_only_its_teammate_saw(lab_pair):
    world, _, result = lab_pair
    sensor = SimulatedSensor(world, result.options.camera, None)
    z_max = result.options.planner_options.model.z_max_m
    for robot in result.robots:
        own = AngleGrid(world.geometry, robot.grid.layers)
        for c in (c for c in result.captures if c.robot == robot.index):
            obs = sensor.observe(c.x, c.y, c.yaw)
            own.apply(own.panorama_update(c.x, c.y, c.yaw, obs.angles_rad, obs.ranges_m, z_max))
        own_free = own.collapsed() == FREE
        known_free = robot.grid.collapsed() == FREE
        only_teammate = known_free & ~own_free
        # More than a robot's footprint of floor that only the teammate's panoramas showed.
        footprint_m2 = math.pi * result.options.planner_options.robot_radius_m**2
        assert only_teammate.sum() * world.geometry.resolution_m**2 > footprint_m2, robot.index


def _active_goals(history: list[tuple[int, tuple | None]], robot: int) -> list[tuple]:
    """The other robots' active goals: each one's latest decided goal, if it has one."""
    latest: dict[int, tuple | None] = {}
    for r, goal in history:
        latest[r] = goal
    return [g for r, g in latest.items() if r != robot and g is not None]


def test_no_two_robots_are_sent_within_the_exclusion_radius(lab_pair):
    _, recorder, result = lab_pair
    radius = result.options.planner_options.exclusion_radius_m
    history: list[tuple[int, tuple | None]] = []
    constrained = 0
    for request, decision in recorder.plans:
        active = _active_goals(history, request.robot)
        # The mission tells the planner exactly the goals its teammates are heading to.
        assert sorted(request.other_goals) == sorted(active)
        if decision.goal_xy is not None:
            for other in active:
                assert math.dist(decision.goal_xy, other) > radius
            constrained += bool(active)
        history.append((request.robot, decision.goal_xy))
    assert constrained >= 3, "the exclusion was hardly exercised"


def test_robots_only_drive_where_they_fit(lab_pair):
    world, _, result = lab_pair
    g = world.geometry
    fits = traversable_of(world.solid, result.options.planner_options.robot_radius_m, 0.05)
    for robot in result.robots:
        assert robot.travelled_m > 0
        for x, y in robot.trajectory:
            assert fits[g.cell_of_point(x, y)], (robot.index, x, y)


def test_captures_follow_the_shared_clock(lab_pair):
    _, _, result = lab_pair
    times = [c.t for c in result.captures]
    assert times == sorted(times)
    for robot in result.robots:
        mine = [c for c in result.captures if c.robot == robot.index]
        assert [c.index for c in mine] == list(range(len(mine)))
        assert robot.t >= mine[-1].t


def test_a_lone_robot_shares_nothing_and_a_spent_budget_is_the_reason():
    """The budget's last capture leaves no event queued; the reason is still the budget."""
    world = load_world("lab")
    result = SimulatedMission(world, SimOptions(max_panoramas=2)).run()
    assert len(result.captures) == 2
    assert result.termination == BUDGET_REACHED
    assert result.bytes_shared == 0 and result.messages == 0


def test_bad_options_are_refused():
    world = load_world("lab")
    with pytest.raises(ValueError, match="at least one robot"):
        SimOptions(robots=0)
    with pytest.raises(ValueError, match="max_panoramas"):
        SimOptions(max_panoramas=0)
    with pytest.raises(ValueError, match=r"only \d+ starts fit 1.0 m apart .* not 200"):
        SimulatedMission(world, SimOptions(robots=200))
    with pytest.raises(ValueError, match="inside a wall"):
        SimulatedMission(world, SimOptions(starts=((0.6, -0.4),)))


def _cell_centre(world, x_m: float, y_m: float) -> tuple[float, float]:
    """The centre of the cell holding (x, y), as the planners compute their goals."""
    x, y = world.geometry.world_from_cell(*world.geometry.cell_of_point(x_m, y_m))
    return float(x), float(y)


@pytest.mark.parametrize(
    ("pose", "beam_deg", "wall_xy"),
    [
        # The lab's second start lies on a cell corner; the east wall's face is exactly
        # z_max away: lidar and grid must agree that this is no return, and the beam must
        # stop short of the wall cell it would only touch.
        ((-2.0, 1.5), 0, (2.525, 1.525)),
        # A 45 degree beam from a cell centre (a planner's goal) meets the south wall at a
        # cell corner; float rounding puts the end point in the cell diagonal to the one
        # the lidar hit, and the traversal there passes through (frees) the hit wall cell.
        ("cell of (0.375, -1.425)", 315, (1.425, -2.525)),
    ],
    ids=["start-on-a-corner-wall-at-z_max", "diagonal-beam-to-a-corner"],
)
@pytest.mark.parametrize("beams", [360, SCAN_BEAMS])
def test_exact_scans_never_free_a_wall_cell(pose, beam_deg, wall_xy, beams):
    world = load_world("lab")
    if isinstance(pose, str):
        pose = _cell_centre(world, 0.375, -1.425)
    row, col = world.geometry.cell_of_point(*wall_xy)
    assert world.solid[row, col]
    obs = SimulatedSensor(world, SimOptions().camera, None, beams=beams).observe(*pose, 0.0)
    measured = obs.ranges_m[beam_deg * beams // 360]
    assert measured == math.inf or measured == pytest.approx(math.dist(pose, wall_xy), abs=0.04)
    grid = AngleGrid(world.geometry, 4)
    grid.apply(grid.panorama_update(*pose, 0.0, obs.angles_rad, obs.ranges_m, 4.5))
    assert grid.log_odds[:, row, col].min() >= 0


def test_the_angle_planner_covers_the_hallway():
    """A full run (no budget) on the paper's hallway sees nearly all reachable free space."""
    world = load_world("hallway")
    result = SimulatedMission(world, SimOptions(planner="angle")).run()
    assert result.termination != BUDGET_REACHED
    metrics = run_metrics(result)
    assert metrics["coverage_line_of_sight"] >= 0.95
    assert metrics["area_covered_m2"] >= 0.9 * metrics["reachable_free_m2"]


def test_the_core_counts_the_panoramas_taken_at_refining_goals_for_the_refine_budget():
    """A capture counts as refining when the robot's goal came from a refining decision;
    a robot's first panorama and every exploring goal count as exploring. With
    refine_budget the mission ends on the budget, at the counts its reason gives."""
    world = load_world("small_house")
    options = planner_spec("angle").options(refine_budget=0.5)
    result = SimulatedMission(world, SimOptions(planner_options=options)).run()
    goals = [d for d in result.decisions if d.goal_xy is not None]
    refined = sum(d.phase == "refine" for d in goals)
    explored = len(result.captures) - refined
    assert refined >= 1 and explored == 1 + sum(d.phase == "explore" for d in goals)
    last = result.decisions[-1]
    assert last.termination == REFINE_BUDGET_SPENT
    assert last.stop_detail == f"{refined} refining panoramas >= 0.5 x {explored} exploring"
    assert refined == math.ceil(0.5 * explored)
