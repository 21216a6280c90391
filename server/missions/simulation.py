"""Headless simulated missions: each robot keeps its own grid, shares patches and goals,
and drives on a common simulated clock (paper 2.3, SPEC 1.4)."""

from __future__ import annotations

import heapq
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from server.explore.grid import AngleGrid
from server.explore.patches import deserialize_patch, serialize_patch
from server.explore.planners import AugmentedFrontierPlanner, Decision, PlannerOptions
from server.explore.registry import planner_spec
from server.missions.core import ALL_IDLE, GREEDY, MissionCore
from server.robots.camera import Camera
from server.robots.sensing import Observation, SimulatedSensor
from server.robots.stitch import Panorama
from server.worlds.starts import check_starts, team_starts
from server.worlds.world import World


@dataclass(frozen=True)
class SimOptions:
    """A simulated mission's settings (metres, seconds)."""

    planner: str = "angle"
    robots: int = 1
    starts: tuple[tuple[float, float], ...] | None = None
    seed: int = 0
    max_panoramas: int | None = None
    panorama_width: int | None = None
    assignment: str = GREEDY
    """How robots that need goals together share them (missions.core: greedy or auction)."""
    speed_mps: float = 0.5
    capture_seconds: float = 36.0
    camera: Camera = field(default_factory=Camera)
    planner_options: PlannerOptions | None = None
    """None: the planner's defaults, costing time at this speed and capture time."""

    def __post_init__(self) -> None:
        if self.planner_options is None:
            options = planner_spec(self.planner).options(
                speed_mps=self.speed_mps, capture_s=self.capture_seconds
            )
            object.__setattr__(self, "planner_options", options)
        if self.robots < 1:
            raise ValueError("a mission needs at least one robot")
        if self.speed_mps <= 0 or self.capture_seconds < 0:
            raise ValueError("speed must be positive and capture time >= 0")
        if self.max_panoramas is not None and self.max_panoramas < 1:
            raise ValueError("max_panoramas must be >= 1")


YAW_LIMIT = 3.141592


@dataclass(frozen=True)
class Capture:
    """One panorama: which robot, its index on that robot, the pose and simulated time."""

    robot: int
    index: int
    x: float
    y: float
    yaw: float
    t: float

    def to_dict(self) -> dict:
        return {
            "robot": self.robot,
            "index": self.index,
            "x": round(self.x, 4),
            "y": round(self.y, 4),
            # Rounded within [-pi, pi]: round(pi, 6) is 3.141593, just past pi.
            "yaw": min(max(round(self.yaw, 6), -YAW_LIMIT), YAW_LIMIT),
            "t": round(self.t, 3),
        }


@dataclass
class RobotState:
    """A simulated robot: its pose and clock, its own grid (its panoramas and the patches it
    received), and where it drove."""

    index: int
    xy: tuple[float, float]
    grid: AngleGrid | None
    t: float = 0.0
    yaw: float = 0.0
    travelled_m: float = 0.0
    trajectory: list[tuple[float, float]] = field(default_factory=list)
    busy_s: float = 0.0
    """Simulated seconds spent driving or capturing; the rest of the mission it waits."""


@dataclass
class MissionResult:
    """Everything a run produced, for the writers and the evaluation."""

    world: World
    options: SimOptions
    starts: list[tuple[float, float]]
    captures: list[Capture]
    decisions: list[Decision]
    panoramas: list[Panorama | None]
    team_grid: AngleGrid
    robots: list[RobotState]
    termination: str
    bytes_shared: int
    messages: int
    wall_seconds: float
    decision_seconds: list[tuple[float, int]] = field(default_factory=list)
    """Wall seconds of each planning call of the core and how many robots it decided for."""

    @property
    def sim_seconds(self) -> float:
        return max((r.t for r in self.robots), default=0.0)


ProgressFn = Callable[[Capture], None]


class SimulatedMission:
    """Drives the mission core with simulated robots on a common simulated clock.

    Events are (time, robot) arrivals at goals, handled in time order: the robot captures a
    panorama, the core inserts it, the robot broadcasts its patch, the core assigns its next
    goal (broadcast too) and the robot drives there. Sharing is instant, so every robot's own
    grid equals the core's team grid at all times (tests/missions check it).
    """

    def __init__(self, world: World, options: SimOptions, sensor: SimulatedSensor | None = None):
        self.world = world
        self.options = options
        radius_m = options.planner_options.robot_radius_m
        # Given starts, else the world's defaults; robots beyond them are placed next to the
        # first start (server.worlds.starts.team_starts).
        starts = list(options.starts or world.starts[: options.robots])
        if len(starts) < options.robots:
            starts = list(team_starts(world, starts, options.robots, robot_radius_m=radius_m))
        check_starts(world, starts, radius_m)
        self.starts = [tuple(map(float, s)) for s in starts[: options.robots]]
        self.sensor = sensor or SimulatedSensor(
            world, options.camera, options.panorama_width, seed=options.seed
        )
        self.core = MissionCore.for_team(
            world.geometry,
            options.planner,
            [(str(i), x, y, 0.0) for i, (x, y) in enumerate(self.starts)],
            options.planner_options,
            options.max_panoramas,
            assignment=options.assignment,
        )
        layers = self.core.grid.layers
        self.robots = [
            RobotState(i, xy, AngleGrid(world.geometry, layers), trajectory=[xy])
            for i, xy in enumerate(self.starts)
        ]
        self.captures: list[Capture] = []
        self.panoramas: list[Panorama | None] = []
        self.bytes_shared = 0
        self.messages = 0
        self.decision_seconds: list[tuple[float, int]] = []
        """Wall seconds of each call that planned, and how many goals it gave or refused."""

    def _broadcast(self, payload: bytes) -> None:
        self.bytes_shared += len(payload)
        self.messages += 1

    def _capture(self, robot: RobotState) -> tuple[Capture, tuple[int, ...]]:
        z_max = self.options.planner_options.model.z_max_m
        obs: Observation = self.sensor.observe(*robot.xy, robot.yaw)
        robot.t += self.options.capture_seconds
        robot.busy_s += self.options.capture_seconds
        outcome = self.core.record_capture(
            robot.index, (*robot.xy, robot.yaw), obs.angles_rad, obs.ranges_m, z_max
        )
        capture = Capture(robot.index, outcome.capture.index, *robot.xy, robot.yaw, robot.t)
        self.captures.append(capture)
        self.panoramas.append(obs.panorama)
        robot.grid.apply(outcome.update)
        if len(self.robots) > 1:
            # Teammates merge the patch: the same bytes they would receive over the radio.
            payload = serialize_patch(outcome.update)
            self._broadcast(payload)
            received = deserialize_patch(payload)
            for other in self.robots:
                if other is not robot:
                    other.grid.apply(received)
        return capture, outcome.replan

    def _assign(self, indices: list[int], events: list) -> None:
        """Ask the core for these robots' next goals together; drive there, queue arrivals."""
        started = time.perf_counter()
        assignments = self.core.assign_team(indices)
        planned = sum(a.decision is not None for a in assignments)
        if planned:
            self.decision_seconds.append((time.perf_counter() - started, planned))
        for assignment in assignments:
            if assignment.go:
                self._drive(self.robots[assignment.robot], assignment, events)

    def _drive(self, robot: RobotState, assignment, events: list) -> None:
        if assignment.decision is not None and len(self.robots) > 1:
            goal = {"robot": robot.index, "goal": assignment.goal_xy}
            self._broadcast(json.dumps(goal).encode())
        path = assignment.path_xy
        robot.travelled_m = self.core.robots[robot.index].travelled_m  # the core counts it
        robot.trajectory.extend(map(tuple, path[1:].tolist()))
        robot.t += assignment.path_m / self.options.speed_mps
        robot.busy_s += assignment.path_m / self.options.speed_mps
        if len(path) > 1:
            dx, dy = path[-1] - path[-2]
            robot.yaw = math.atan2(dy, dx)
        robot.xy = tuple(assignment.goal_xy)
        heapq.heappush(events, (robot.t, robot.index))

    def run(self, progress: ProgressFn | None = None) -> MissionResult:
        started = time.perf_counter()
        events: list[tuple[float, int]] = []
        self._assign([r.index for r in self.robots], events)
        while events:
            # Robots arriving at the same instant capture first, then get goals together.
            t, i = heapq.heappop(events)
            batch = [i]
            while events and events[0][0] == t:
                batch.append(heapq.heappop(events)[1])
            replan: set[int] = set()
            for i in batch:
                capture, again = self._capture(self.robots[i])
                replan.update(again)
                if progress:
                    progress(capture)
            waiting = sorted(replan.difference(batch))
            for j in waiting:
                other = self.robots[j]
                other.t = max(other.t, t)
            self._assign(batch + waiting, events)
        return MissionResult(
            self.world,
            self.options,
            self.starts,
            self.captures,
            self.core.decisions,
            self.panoramas,
            self.core.grid,
            self.robots,
            self.core.termination() or ALL_IDLE,
            self.bytes_shared,
            self.messages,
            time.perf_counter() - started,
            self.decision_seconds,
        )


def augment(result: MissionResult, count: int, sensor: SimulatedSensor) -> MissionResult:
    """The augmented-frontier baseline: `count` panoramas evenly spaced along the frontier
    robots' travelled paths (split by path length), captured and inserted in order."""
    robots = result.robots
    lengths = np.array([max(r.travelled_m, 1e-9) for r in robots])
    share = np.maximum(1, np.round(count * lengths / lengths.sum()).astype(int))
    while share.sum() > count and share.max() > 1:
        share[np.argmax(share)] -= 1
    while share.sum() < count:
        share[np.argmax(lengths / share)] += 1
    z_max = result.options.planner_options.model.z_max_m
    speed = result.options.speed_mps
    team = AngleGrid(result.world.geometry, result.team_grid.layers)
    captures, panoramas = [], []
    for robot, n in zip(robots, share, strict=True):
        path = np.array(robot.trajectory)
        points = AugmentedFrontierPlanner.capture_points(path, int(n))
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        for k, (x, y) in enumerate(points):
            s = float(arc[np.hypot(*(path - (x, y)).T).argmin()])  # distance driven to here
            obs = sensor.observe(float(x), float(y), 0.0)
            team.apply(team.panorama_update(x, y, 0.0, obs.angles_rad, obs.ranges_m, z_max))
            t = s / speed + (k + 1) * result.options.capture_seconds
            captures.append(Capture(robot.index, k, float(x), float(y), 0.0, t))
            panoramas.append(obs.panorama)
    result.captures, result.panoramas, result.team_grid = captures, panoramas, team
    return result
