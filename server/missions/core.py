"""The mission core: one team's policy, whoever drives it.

`vantage explore` drives it on a simulated clock (missions/simulation.py); the server drives
it with robots over the protocol (missions/live.py). It holds the team grid and the planner,
and owns every rule of the policy: a robot's first panorama is taken where it stands,
teammates' active goals are excluded, the panorama budget counts captures and goals in
flight, a robot whose planner stopped plans again after a teammate's panorama, and the
mission ends with a stated reason. It does no I/O and keeps no clock.

Every robot's grid equals the team grid (every patch reaches every robot), so the core keeps
one grid and one planner (one reward cache) for the team.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from server.explore.geometry import FREE, GridGeometry
from server.explore.grid import AngleGrid, GridUpdate
from server.explore.planners import Decision, PlannerOptions, PlanRequest
from server.explore.registry import planner_spec
from server.explore.reward import RewardSurface

if TYPE_CHECKING:  # the quality map is imported when first asked for (it loads the metric)
    from server.missions.quality_map import PoorWalls

BUDGET_REACHED = "panorama budget reached"
FAILED_GOAL_CAPTURES = 3
"""A goal a robot failed to reach stays excluded for it until the team has taken this many
more panoramas: long enough not to be handed straight back, short enough for a door that
was closed to be tried again."""
FAILED_GOAL_TRIES = 2
"""When the planner would stop with a robot's failed goals kept from it (no other
candidate left, or none worth a panorama), the robot tries a failed goal again rather than
stop, until that goal has failed this many times: one refusal (a person
in a doorway) does not end a mission, a wall Nav2 cannot pass does."""
ALL_IDLE = "every robot has stopped"

GREEDY = "greedy"
"""Each robot takes its own best goal in turn, teammates' goals excluded (the paper's rule)."""
AUCTION = "auction"
"""Robots that need a goal at the same moment bid their best ratio; the highest bid wins, the
others bid again without it (a sequential single-item auction)."""
ASSIGNMENTS = (GREEDY, AUCTION)


class Phase(StrEnum):
    """Where one robot is in the policy."""

    OFFLINE = "offline"
    """Not connected (server only); takes no part until it connects."""
    IDLE = "idle"
    """Waiting for a goal (also when held by the budget or a pause)."""
    DRIVING = "driving"
    """Has a goal and will capture a panorama there."""
    DONE = "done"
    """Its planner stopped; it plans again after a teammate's panorama."""
    LOST = "lost"
    """Its connection dropped; its goal was released."""
    STOPPED = "stopped"


ACTIVE = frozenset({Phase.IDLE, Phase.DRIVING, Phase.DONE})


@dataclass
class FailedGoal:
    """A goal a robot could not reach."""

    xy: tuple[float, float]
    until: int
    """The team capture count until which the robot keeps away from it."""
    failures: int = 1
    """How often the robot failed there (within the exclusion radius) while it was kept."""


@dataclass
class TeamRobot:
    """One robot as the policy sees it (map frame, metres, radians)."""

    index: int
    name: str
    x: float
    y: float
    yaw: float = 0.0
    phase: Phase = Phase.IDLE
    goal: tuple[float, float] | None = None
    """The goal teammates exclude: a planned goal, not the first capture where it stands."""
    captures: int = 0
    """Panoramas it has taken, which is also the index of its next one."""
    travelled_m: float = 0.0
    stop_reason: str | None = None
    """Its planner's reason with its numbers, while DONE."""
    refining_goal: bool = False
    """Whether its goal is a refining one (the decision's phase)."""
    failed_goals: list[FailedGoal] = field(default_factory=list)
    """Goals it could not reach lately, one per place (the exclusion radius)."""
    first_failures: int = 0
    """Times it reported its first goal, the panorama where it stands, failed (it could not
    turn, say). After FAILED_GOAL_TRIES its planner chooses that goal too."""


@dataclass(frozen=True)
class TeamCapture:
    """One panorama of the team, in capture order."""

    robot: int
    index: int
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Assignment:
    """What one robot is told: go to goal_xy along path_xy, or hold for hold_reason."""

    robot: int
    goal_xy: tuple[float, float] | None
    path_xy: np.ndarray
    """(n, 2) metres, from the robot to the goal; empty when holding."""
    decision: Decision | None = None
    """The planner's record, when the core planned (not for the first capture)."""
    hold_reason: str | None = None

    @property
    def go(self) -> bool:
        return self.goal_xy is not None

    @property
    def path_m(self) -> float:
        """The length of the drive, metres."""
        return path_length_m(self.path_xy)


@dataclass(frozen=True)
class CaptureOutcome:
    """What a panorama changed: the grid update (the patch teammates merge) and the robots
    that may plan again."""

    capture: TeamCapture
    update: GridUpdate
    replan: tuple[int, ...]


def path_length_m(path_xy: np.ndarray) -> float:
    """Length of a (n, 2) polyline, metres."""
    path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0


@dataclass
class MissionCore:
    """The policy of one mission. Not thread-safe: one caller at a time (the server calls
    it from the mission's single worker thread)."""

    geometry: GridGeometry
    planner_name: str
    robots: list[TeamRobot]
    options: PlannerOptions | None = None
    """None: the planner's defaults."""
    max_panoramas: int | None = None
    surface: RewardSurface | None = None
    """A reward cache to plan with (the CSQMI planners build their own otherwise)."""
    assignment: str = GREEDY
    """How robots that need a goal together share them out: GREEDY or AUCTION."""
    captures: list[TeamCapture] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    refining_panoramas: int = 0
    """Captures taken at refining goals (the rest explored, or were a robot's first); a
    restored panorama counts as exploring, since its decision is not replayed."""
    _wall_shares: tuple[int, tuple[float | None, float | None]] | None = field(
        default=None, init=False, repr=False
    )
    """(captures, (share, full segments' share)) of the last _wall_quality answer."""
    _poor_walls: tuple[int, PoorWalls] | None = field(default=None, init=False, repr=False)
    """(captures when last found anew, the walls as of the last wall_gains call)."""

    def __post_init__(self) -> None:
        if self.assignment not in ASSIGNMENTS:
            raise ValueError(
                f"unknown assignment '{self.assignment}': one of {', '.join(ASSIGNMENTS)}"
            )
        spec = planner_spec(self.planner_name)
        self.spec = spec
        if self.options is None:
            self.options = spec.options()
        self.grid = AngleGrid(self.geometry, spec.layers)
        # Augmented frontier drives as frontier; its panoramas are placed after the run.
        self.planner = planner_spec(spec.drives_as).make(self.options, self.surface)

    @classmethod
    def for_team(
        cls,
        geometry: GridGeometry,
        planner: str,
        poses: Sequence[tuple[str, float, float, float]],
        options: PlannerOptions | None = None,
        max_panoramas: int | None = None,
        phase: Phase = Phase.IDLE,
        assignment: str = GREEDY,
    ) -> MissionCore:
        """A core for robots (name, x, y, yaw), all in `phase`."""
        robots = [TeamRobot(i, n, x, y, yaw, phase) for i, (n, x, y, yaw) in enumerate(poses)]
        return cls(geometry, planner, robots, options, max_panoramas, assignment=assignment)

    # -- what the robots report ---------------------------------------------------------

    def restore(self, robot: int, pose, angles_rad, ranges_m, z_max_m: float) -> None:
        """Replay a stored panorama (after a restart): the grid and counts, no policy."""
        self._insert(self.robots[robot], pose, angles_rad, ranges_m, z_max_m)

    def record_capture(
        self, robot: int, pose, angles_rad, ranges_m, z_max_m: float
    ) -> CaptureOutcome:
        """Robot `robot` took a panorama at pose (x, y, yaw) with this planning scan."""
        r = self.robots[robot]
        capture, update = self._insert(r, pose, angles_rad, ranges_m, z_max_m)
        if r.goal is not None and r.refining_goal:
            self.refining_panoramas += 1
        r.goal = None
        if r.phase in ACTIVE:
            r.phase = Phase.IDLE
        replan = tuple(o.index for o in self.robots if o is not r and o.phase is Phase.DONE)
        return CaptureOutcome(capture, update, replan)

    def _insert(self, r: TeamRobot, pose, angles_rad, ranges_m, z_max_m):
        x, y, yaw = (float(v) for v in pose)
        update = self.grid.panorama_update(x, y, yaw, angles_rad, ranges_m, z_max_m)
        self.planner.observe(self.grid.apply(update))
        capture = TeamCapture(r.index, r.captures, x, y, yaw)
        self.captures.append(capture)
        r.x, r.y, r.yaw = x, y, yaw
        r.captures += 1
        return capture, update

    def move(self, robot: int, x: float, y: float, yaw: float) -> None:
        r = self.robots[robot]
        r.x, r.y, r.yaw = float(x), float(y), float(yaw)

    # -- connections and the operator ---------------------------------------------------

    def connect(self, robot: int) -> None:
        self.robots[robot].phase = Phase.IDLE

    def release(self, robot: int, phase: Phase = Phase.IDLE) -> tuple[int, ...]:
        """Drop the robot's goal (paused, lost, held) and put it in `phase`. Returns the idle
        robots that may get a goal now that a budget slot it held is free."""
        r = self.robots[robot]
        held = r.phase is Phase.DRIVING
        r.goal, r.phase, r.stop_reason = None, phase, None
        if not held or self.max_panoramas is None:
            return ()
        return tuple(o.index for o in self.robots if o is not r and o.phase is Phase.IDLE)

    def fail_goal(self, robot: int) -> tuple[int, ...]:
        """The robot could not reach its goal: release it (IDLE, planning again) and exclude
        that goal for this robot for FAILED_GOAL_CAPTURES team panoramas. Its first goal, the
        panorama where it stands, is counted instead (first_failures): after FAILED_GOAL_TRIES
        its planner chooses, and a robot it finds no goal for stops, saying so. Returns
        release's robots that may now get a goal."""
        r = self.robots[robot]
        if r.goal is None and r.captures == 0 and r.phase is Phase.DRIVING:
            r.first_failures += 1  # its first panorama, where it stands
        if r.goal is not None:
            until = len(self.captures) + FAILED_GOAL_CAPTURES
            radius = self.options.exclusion_radius_m
            same = next((f for f in r.failed_goals if math.dist(f.xy, r.goal) <= radius), None)
            if same is not None:
                same.until, same.failures = until, same.failures + 1
            else:
                r.failed_goals.append(FailedGoal(r.goal, until))
        return self.release(robot, Phase.IDLE)

    def stop(self) -> None:
        for r in self.robots:
            r.goal, r.phase = None, Phase.STOPPED

    # -- the policy ---------------------------------------------------------------------

    def budget_spent(self) -> bool:
        return self.max_panoramas is not None and len(self.captures) >= self.max_panoramas

    def assign(self, robot: int) -> Assignment:
        """The robot's next goal, or why it holds."""
        return self.assign_team((robot,))[0]

    def assign_team(self, robots: Sequence[int]) -> list[Assignment]:
        """Next goals for robots that need one at the same moment, in the order given.

        GREEDY plans them one after another, each excluding the goals given before it.
        AUCTION plans each one, gives the best ratio its goal, and has only the robots whose
        goal fell within the exclusion radius of the winner's plan again (the others' best
        is unchanged), until every robot has a goal or has stopped. One robot: the same.
        """
        out: dict[int, Assignment] = {}
        bidders = []
        for i in robots:
            r = self.robots[i]
            if self._budget_full(r):
                out[i] = self._hold(r, BUDGET_REACHED)
            elif r.captures == 0 and r.first_failures < FAILED_GOAL_TRIES:
                # The first panorama is taken where the robot stands.
                r.phase, r.goal = Phase.DRIVING, None
                here = (r.x, r.y)
                out[i] = Assignment(r.index, here, np.array([here], dtype=float))
            elif self.assignment == GREEDY:
                out[i] = self._commit(r, self._plan(r))
            else:
                bidders.append(r)
        bids = {r.index: self._plan(r) for r in bidders}
        while bids:
            i = max(bids, key=lambda k: (bids[k].goal_xy is not None, bids[k].ratio, -k))
            winner = self.robots[i]
            out[i] = self._commit(winner, bids.pop(i))
            if winner.goal is None:
                for k in list(bids):  # every bid left has stopped too: nothing to win
                    out[k] = self._commit(self.robots[k], bids.pop(k))
                break
            radius = self.options.exclusion_radius_m
            for k, bid in bids.items():
                r = self.robots[k]
                if self._budget_full(r):
                    bids[k] = None
                elif bid.goal_xy is not None and math.dist(bid.goal_xy, winner.goal) <= radius:
                    bids[k] = self._plan(r)
            for k in [k for k, bid in bids.items() if bid is None]:
                del bids[k]
                out[k] = self._hold(self.robots[k], BUDGET_REACHED)
        return [out[i] for i in robots]

    def _budget_full(self, r: TeamRobot) -> bool:
        """Whether the budget is spent by captures and teammates' goals in flight; if so the
        robot holds (IDLE, no goal)."""
        in_flight = sum(o.phase is Phase.DRIVING for o in self.robots if o is not r)
        if self.max_panoramas is None or len(self.captures) + in_flight < self.max_panoramas:
            return False
        r.phase, r.goal = Phase.IDLE, None
        return True

    def _plan(self, r: TeamRobot) -> Decision:
        """The planner's decision for r, its failed goals excluded. When the planner stops
        so, the goals it failed fewer than FAILED_GOAL_TRIES times are tried again (the
        decision says `retry`)."""
        r.failed_goals = [f for f in r.failed_goals if f.until > len(self.captures)]
        decision = self._plan_excluding(r, r.failed_goals)
        kept = [f for f in r.failed_goals if f.failures >= FAILED_GOAL_TRIES]
        if decision.goal_xy is not None or len(kept) == len(r.failed_goals):
            return decision
        retried = self._plan_excluding(r, kept)
        if retried.goal_xy is None:
            return decision
        return dataclasses.replace(retried, retry=True)

    def _plan_excluding(self, r: TeamRobot, failed: Sequence[FailedGoal]) -> Decision:
        request = PlanRequest(
            self.grid, (r.x, r.y), self.goals_except(r.index),
            tuple((c.x, c.y) for c in self.captures), r.index, tuple(f.xy for f in failed),
            self.poorly_imaged, self.wall_gains, self.full_poorly_imaged,
            (len(self.captures) - self.refining_panoramas, self.refining_panoramas),
        )  # fmt: skip
        return self.planner.plan(request)

    def _commit(self, r: TeamRobot, decision: Decision) -> Assignment:
        """Give the robot the decision's goal, or put it DONE with the planner's reason."""
        self.decisions.append(decision)
        if decision.goal_xy is None:
            r.phase, r.goal = Phase.DONE, None
            r.stop_reason = decision.stop_reason
            if r.captures == 0 and r.first_failures:
                r.stop_reason = (
                    f"its first panorama, where it stands, failed {r.first_failures} times, "
                    f"and its planner found no other goal: {decision.stop_reason}"
                )
            return self._hold(r, r.stop_reason or ALL_IDLE, decision)
        r.phase, r.goal, r.stop_reason = Phase.DRIVING, tuple(decision.goal_xy), None
        r.refining_goal = decision.phase == "refine"
        assignment = Assignment(r.index, r.goal, decision.path_xy, decision)
        r.travelled_m += assignment.path_m
        return assignment

    @staticmethod
    def _hold(r: TeamRobot, reason: str, decision: Decision | None = None) -> Assignment:
        return Assignment(r.index, None, np.zeros((0, 2)), decision, reason)

    def poorly_imaged(self) -> float | None:
        """The share of the team's known wall segments seen under 20 px from its captures
        (the live quality map's; only those at least refine_poor_min_m long), None on a
        one-layer grid (it cannot tell which side of a wall was seen) or before any wall is
        seen. Kept until the team has 4 % more panoramas (every one, below 50): on willow
        the map takes most of a second, and a large team's robots ask at nearly every
        panorama near the end."""
        return self._wall_quality()[0]

    def full_poorly_imaged(self) -> float | None:
        """The same share among the full 10 cm segments (quality_map.FULL_SEGMENT_M), from
        the same scoring of the known walls."""
        return self._wall_quality()[1]

    def _wall_quality(self) -> tuple[float | None, float | None]:
        """(poorly_imaged, full_poorly_imaged), scored anew once the cache is stale."""
        n = len(self.captures)
        if _stale(self._wall_shares, n):
            shares = (None, None)
            if self.grid.layers == 4 and self.captures:
                from server.missions.quality_map import FULL_SEGMENT_M, poorly_imaged_shares

                xy = [(c.x, c.y) for c in self.captures]
                lengths = (self.options.refine_poor_min_m, FULL_SEGMENT_M)
                shares = poorly_imaged_shares(self.grid, xy, lengths)
            self._wall_shares = (n, shares)
        return self._wall_shares[1]

    def wall_gains(self, candidates_xy) -> np.ndarray | None:
        """int (k,): how many known wall segments (the faces PlannerOptions.refine_walls
        names) still under 20 px each candidate would image at 20 px or more; None on a
        one-layer grid. The walls are found again once the team has 4 % more panoramas (as
        poorly_imaged); in between, only the segments the newer captures lift are dropped."""
        if self.grid.layers != 4 or not self.captures:
            return None
        from server.missions.quality_map import PoorWalls

        xy = [(c.x, c.y) for c in self.captures]
        n = len(xy)
        if _stale(self._poor_walls, n):
            walls = PoorWalls.of(self.grid, xy, faces=self.options.refine_walls)
            self._poor_walls = (n, walls)
        else:
            found, walls = self._poor_walls
            self._poor_walls = (found, walls.lifted(xy))
        return self._poor_walls[1].gains(candidates_xy)

    def goals_except(self, robot: int) -> tuple[tuple[float, float], ...]:
        """Teammates' active goals, which the planner excludes."""
        return tuple(
            o.goal
            for o in self.robots
            if o.index != robot and o.goal is not None and o.phase is Phase.DRIVING
        )

    def termination(self) -> str | None:
        """Why the mission is over, or None while a robot can still capture."""
        if self.budget_spent():
            return BUDGET_REACHED
        active = [r for r in self.robots if r.phase in ACTIVE]
        if not active or any(r.phase is not Phase.DONE for r in active):
            return None
        return "; ".join(sorted({r.stop_reason for r in active if r.stop_reason})) or ALL_IDLE

    def free_area_m2(self) -> float:
        """Known free area of the team map."""
        free = np.count_nonzero(self.grid.collapsed() == FREE)
        return round(free * self.geometry.resolution_m**2, 2)


def _stale(cached: tuple | None, captures: int) -> bool:
    """Whether a (captures, value) cache of the team's known walls is due again: none yet,
    or the team has 4 % more panoramas (every one below 50)."""
    return cached is None or captures >= cached[0] + max(1, captures // 25)
