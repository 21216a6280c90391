"""MissionCore.fail_goal: a goal the robot could not reach is released and kept from it a while."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from server.explore.decision import PLAIN_LAYERS
from server.explore.registry import planner_spec
from server.missions.core import (
    FAILED_GOAL_CAPTURES,
    FAILED_GOAL_TRIES,
    FailedGoal,
    MissionCore,
    Phase,
)
from server.robots.camera import Camera
from server.robots.sensing import SimulatedSensor
from server.worlds.world import load_world


def capture(core: MissionCore, sensor: SimulatedSensor, robot: int = 0) -> None:
    r = core.robots[robot]
    obs = sensor.observe(r.x, r.y, r.yaw)
    core.record_capture(robot, (r.x, r.y, r.yaw), obs.angles_rad, obs.ranges_m, 4.5)


def test_failed_goal_is_released_and_excluded_for_a_few_panoramas():
    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    (x, y) = lab.starts[0]
    core = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)])
    assert core.assign(0).goal_xy == (x, y)  # the first panorama where it stands
    capture(core, sensor)
    failed = core.assign(0).goal_xy
    assert failed is not None and core.robots[0].phase is Phase.DRIVING

    assert core.fail_goal(0) == ()
    r = core.robots[0]
    assert r.phase is Phase.IDLE and r.goal is None
    assert r.failed_goals == [FailedGoal(failed, 1 + FAILED_GOAL_CAPTURES)]

    replanned = core.assign(0).goal_xy
    radius = core.options.exclusion_radius_m
    assert replanned is not None and math.dist(replanned, failed) >= radius - 1e-9
    for _ in range(FAILED_GOAL_CAPTURES):
        r.x, r.y = core.assign(0).goal_xy or (r.x, r.y)
        capture(core, sensor)
    core.assign(0)
    assert r.failed_goals == []  # expired: the goal may be tried again


def test_a_failed_goal_is_tried_again_when_nothing_else_is_left_and_not_after_twice():
    """The lab's third goal is its last (with the plain layers at the 90 nats refine bar,
    the default before 2026-12-24; today's refines on there): excluding it after a failure
    would end the mission at once, so the robot tries it again (the decision says retry);
    after it failed there FAILED_GOAL_TRIES times the robot keeps away and stops, with the
    planner's reason."""
    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    plain = planner_spec("angle").options(**PLAIN_LAYERS)
    core = MissionCore.for_team(lab.geometry, "angle", [("a", *lab.starts[0], 0.0)], plain)
    r = core.robots[0]
    core.assign(0)
    capture(core, sensor)
    for _ in range(2):
        r.x, r.y = core.assign(0).goal_xy
        capture(core, sensor)
    last = core.assign(0)
    assert last.go and not last.decision.retry

    for tries in range(1, FAILED_GOAL_TRIES):
        core.fail_goal(0)
        assert [(f.xy, f.failures) for f in r.failed_goals] == [(last.goal_xy, tries)]
        again = core.assign(0)
        assert again.decision.retry and again.goal_xy == last.goal_xy
    core.fail_goal(0)
    assert r.failed_goals[0].failures == FAILED_GOAL_TRIES
    stopped = core.assign(0)
    assert not stopped.go and r.phase is Phase.DONE
    assert not stopped.decision.retry and stopped.decision.termination is not None


def test_the_stop_names_a_failed_goal_when_every_candidate_is_excluded():
    """A 50 m exclusion radius puts every candidate near the failed goal: the stop says so."""
    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    options = dataclasses.replace(planner_spec("angle").options(), exclusion_radius_m=50.0)
    core = MissionCore.for_team(lab.geometry, "angle", [("a", *lab.starts[0], 0.0)], options)
    core.assign(0)
    capture(core, sensor)
    goal = core.assign(0).goal_xy
    for _ in range(FAILED_GOAL_TRIES - 1):
        core.fail_goal(0)
        assert core.assign(0).goal_xy == goal
    core.fail_goal(0)
    stopped = core.assign(0)
    assert not stopped.go
    assert stopped.hold_reason == (
        f"no reachable candidate: all {stopped.decision.candidate_count} candidates lie within "
        "50.0 m of a teammate's goal, a goal it failed to reach or 1.0 m of an earlier panorama"
    )


def test_fail_goal_frees_the_budget_slot_for_a_held_teammate():
    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    starts = [("a", *lab.starts[0], 0.0), ("b", *lab.starts[1], 0.0)]
    core = MissionCore.for_team(lab.geometry, "angle", starts, max_panoramas=3)
    for robot in (0, 1):
        core.assign(robot)
        capture(core, sensor, robot)
    assert core.assign(0).go  # 2 captures + 1 in flight = the budget
    assert not core.assign(1).go and core.robots[1].phase is Phase.IDLE
    assert core.fail_goal(0) == (1,)


def test_the_core_reports_its_known_walls_quality_and_only_from_the_angle_layers():
    """MissionCore.poorly_imaged is the share of the live quality map's seen known wall
    pieces under 20 px, by count (the console weighs them by length), kept until the next
    capture; a one-layer grid cannot tell the sides apart."""
    from server.evaluation.metric import quality_summary
    from server.missions.quality_map import compute_quality

    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    (x, y) = lab.starts[0]
    core = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)])
    assert core.poorly_imaged() is None  # no capture yet
    core.assign(0)
    capture(core, sensor)
    pieces = compute_quality(0, core.grid, [(x, y)]).segment_px
    expected = quality_summary(pieces)["share_seen_under_threshold"]
    assert core.poorly_imaged() == expected is not None
    r = core.robots[0]
    r.x, r.y = core.assign(0).goal_xy
    capture(core, sensor)
    xy = [(c.x, c.y) for c in core.captures]
    pieces = compute_quality(0, core.grid, xy).segment_px
    assert core.poorly_imaged() == quality_summary(pieces)["share_seen_under_threshold"]
    flat = MissionCore.for_team(lab.geometry, "occupancy", [("a", x, y, 0.0)])
    flat.assign(0)
    capture(flat, sensor)
    assert flat.poorly_imaged() is None


def test_the_core_can_count_only_full_segments_of_known_wall():
    """With refine_poor_min_m the share counts only the known wall segments at least that
    long: seen ones under 20 px over seen ones, among them, by hand from the map's segments.
    full_poorly_imaged counts the full 10 cm ones (9 cm or more) whatever that option."""
    import numpy as np

    from server.explore.registry import planner_spec
    from server.missions.quality_map import PAPER_WIDTH_PX, _known_wall_pixels

    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    (x, y) = lab.starts[0]
    options = planner_spec("angle").options(refine_poor_min_m=0.09)
    core = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)], options)
    core.assign(0)
    capture(core, sensor)
    r = core.robots[0]
    r.x, r.y = core.assign(0).goal_xy
    capture(core, sensor)
    xy = np.array([(c.x, c.y) for c in core.captures])
    segments, px = _known_wall_pixels(core.grid, core.grid.collapsed(), xy, PAPER_WIDTH_PX)
    full = segments.length_m >= 0.09
    assert 0 < full.sum() < len(segments)  # the lab's known walls have fragments too
    seen = full & (px > 0)
    expected = round(int((seen & (px < 20)).sum()) / int(seen.sum()), 4)
    assert core.poorly_imaged() == expected
    assert core.full_poorly_imaged() == expected  # FULL_SEGMENT_M: the same 9 cm
    default = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)])
    default.grid, default.captures = core.grid, core.captures  # the same map and captures
    assert default.full_poorly_imaged() == expected != default.poorly_imaged()
    with pytest.raises(ValueError, match=r"refine poor min must be 0-0\.1 m"):
        planner_spec("angle").options(refine_poor_min_m=0.5)


@pytest.mark.parametrize("walls", ["seen", "all"])
def test_the_core_counts_the_poorly_imaged_wall_a_view_would_lift(walls):
    """MissionCore.wall_gains: for each candidate, the known wall segments that no capture
    images at 20 px yet and that a panorama there would, scored with and without that one
    more capture, on the angle layers only. The segments: the live quality map's (faces whose
    side was seen, refine_walls "seen") or every face between a known wall and the reachable
    known free space ("all")."""
    from server.evaluation.metric import DEFAULT_THRESHOLD_PX, segment_pixels, wall_segments
    from server.explore.geometry import FREE, OCCUPIED
    from server.explore.registry import planner_spec
    from server.missions.quality_map import known_wall_segments, reachable_known_free

    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    (x, y) = lab.starts[0]
    options = planner_spec("angle").options(refine_walls=walls)
    core = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)], options)
    assert core.wall_gains([(x, y)]) is None  # no capture yet
    core.assign(0)
    capture(core, sensor)
    r = core.robots[0]
    r.x, r.y = core.assign(0).goal_xy
    capture(core, sensor)
    xy = [(c.x, c.y) for c in core.captures]
    states = core.grid.collapsed()
    reachable = reachable_known_free(states, lab.geometry, xy)
    occupied = states == OCCUPIED
    seen_sides = known_wall_segments(core.grid, reachable)
    every_face = wall_segments(occupied, lab.geometry, reachable)
    assert len(every_face) > len(seen_sides)  # some faces' sides are not yet seen
    segments = seen_sides if walls == "seen" else every_face
    before = segment_pixels(occupied, lab.geometry, segments, xy)
    rng = np.random.default_rng(1)
    free = np.argwhere(states == FREE)
    rows, cols = free[rng.choice(len(free), 12, replace=False)].T
    candidates = np.stack(lab.geometry.world_from_cell(rows, cols), axis=1)
    expected = [
        int(np.count_nonzero(
            (segment_pixels(occupied, lab.geometry, segments, [*xy, tuple(c)])
             >= DEFAULT_THRESHOLD_PX) & (before < DEFAULT_THRESHOLD_PX)
        ))
        for c in candidates
    ]  # fmt: skip
    assert core.wall_gains(candidates).tolist() == expected
    assert max(expected) > 0  # the check can tell a lifting view from one that lifts nothing
    flat = MissionCore.for_team(lab.geometry, "occupancy", [("a", x, y, 0.0)])
    flat.assign(0)
    capture(flat, sensor)
    assert flat.wall_gains(candidates) is None


def test_poor_walls_lifted_by_later_captures_are_those_found_again():
    """PoorWalls.lifted (between the core's full recomputations) drops exactly the segments
    the newer captures image at 20 px: on an unchanged map it equals finding them anew."""
    from server.missions.quality_map import PoorWalls

    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    (x, y) = lab.starts[0]
    core = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)])
    for _ in range(3):
        r = core.robots[0]
        r.x, r.y = core.assign(0).goal_xy
        capture(core, sensor)
    xy = [(c.x, c.y) for c in core.captures]
    first = PoorWalls.of(core.grid, xy[:1])
    lifted, again = first.lifted(xy), PoorWalls.of(core.grid, xy)

    def key(walls):
        return sorted(map(tuple, np.round(np.hstack([walls.segments.p0, walls.segments.p1]), 6)))

    assert len(again.segments) < len(first.segments)  # the later captures lifted some
    assert key(lifted) == key(again) and lifted.captures == again.captures == 3


def test_a_first_panorama_that_fails_where_the_robot_stands_is_not_sent_again_forever():
    """The first goal is the robot's own place and has no planned goal to exclude; a robot
    that could not take its panorama there was sent the same goal again at once, forever
    (200 goals in half a second over the robot protocol). It is tried FAILED_GOAL_TRIES
    times; then the planner chooses, and on a map nobody has seen it stops, saying why."""
    lab = load_world("lab")
    (x, y) = lab.starts[0]
    core = MissionCore.for_team(lab.geometry, "angle", [("a", x, y, 0.0)])
    for _ in range(FAILED_GOAL_TRIES):
        first = core.assign(0)
        assert first.go and first.goal_xy == (x, y) and first.decision is None
        assert core.fail_goal(0) == ()
    stopped = core.assign(0)
    assert not stopped.go and stopped.decision is not None
    r = core.robots[0]
    assert r.phase is Phase.DONE and r.first_failures == FAILED_GOAL_TRIES
    assert stopped.hold_reason.startswith(
        f"its first panorama, where it stands, failed {FAILED_GOAL_TRIES} times, and its "
        "planner found no other goal: "
    )
    assert stopped.hold_reason.endswith(stopped.decision.stop_reason)
    assert core.termination() == stopped.hold_reason  # the mission ends, and says why


def test_a_robot_whose_first_panorama_failed_plans_a_goal_on_its_teammates_map():
    lab = load_world("lab")
    sensor = SimulatedSensor(lab, Camera(), None)
    starts = [("a", *lab.starts[0], 0.0), ("b", *lab.starts[1], 0.0)]
    core = MissionCore.for_team(lab.geometry, "angle", starts)
    core.assign(1)
    capture(core, sensor, 1)  # b's panorama maps the room round both
    for _ in range(FAILED_GOAL_TRIES):
        assert core.assign(0).goal_xy == lab.starts[0]
        core.fail_goal(0)
    planned = core.assign(0)
    assert planned.go and planned.decision is not None  # a planned goal, not its own place
    assert core.robots[0].goal == planned.goal_xy
