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
from server.explore.patches import serialize_patch
from server.explore.planners import (
    AugmentedFrontierPlanner,
    CsqmiPlanner,
    Decision,
    PlannerOptions,
    PlanRequest,
)
from server.explore.registry import grid_layers, make_planner
from server.explore.reward import RewardSurface
from server.missions.sensing import Observation, SimulatedSensor
from server.robots.camera import Camera
from server.robots.stitch import Panorama
from server.worlds.starts import check_starts
from server.worlds.world import World

BUDGET_REACHED = "panorama budget reached"
ALL_IDLE = "every robot has stopped"


@dataclass(frozen=True)
class SimOptions:
    """A simulated mission's settings (metres, seconds)."""

    planner: str = "angle"
    robots: int = 1
    starts: tuple[tuple[float, float], ...] | None = None
    seed: int = 0
    max_panoramas: int | None = None
    panorama_width: int | None = None
    speed_mps: float = 0.5
    capture_seconds: float = 36.0
    camera: Camera = field(default_factory=Camera)
    planner_options: PlannerOptions = field(default_factory=PlannerOptions)

    def __post_init__(self) -> None:
        if self.robots < 1:
            raise ValueError("a mission needs at least one robot")
        if self.speed_mps <= 0 or self.capture_seconds < 0:
            raise ValueError("speed must be positive and capture time >= 0")
        if self.max_panoramas is not None and self.max_panoramas < 1:
            raise ValueError("max_panoramas must be >= 1")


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
            "yaw": round(self.yaw, 6),
            "t": round(self.t, 3),
        }


@dataclass
class RobotState:
    """A simulated robot: its pose, own grid and planner, and what it has done."""

    index: int
    xy: tuple[float, float]
    grid: AngleGrid
    planner: object
    t: float = 0.0
    yaw: float = 0.0
    goal: tuple[float, float] | None = None
    travelled_m: float = 0.0
    trajectory: list[tuple[float, float]] = field(default_factory=list)
    stopped: str | None = None
    replan: bool = False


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

    @property
    def sim_seconds(self) -> float:
        return max((r.t for r in self.robots), default=0.0)


ProgressFn = Callable[[Capture], None]


class SimulatedMission:
    """Runs one mission of simulated robots to its end.

    Events are (time, robot) arrivals at goals, handled in time order: the robot captures a
    panorama, inserts it, broadcasts the patch and its capture, plans, broadcasts its goal
    and drives. A robot whose planner stops waits for a teammate's patch to plan again.
    """

    def __init__(self, world: World, options: SimOptions, sensor: SimulatedSensor | None = None):
        self.world = world
        self.options = options
        starts = list(options.starts or world.starts[: options.robots])
        if len(starts) < options.robots:
            raise ValueError(
                f"{options.robots} robots but only {len(starts)} starts "
                f"(world '{world.name}' has {len(world.starts)} default starts; pass --start)"
            )
        check_starts(world, starts, options.planner_options.robot_radius_m)
        self.starts = [tuple(map(float, s)) for s in starts[: options.robots]]
        self.sensor = sensor or SimulatedSensor(
            world,
            options.camera,
            options.panorama_width,
            options.planner_options.beams,
            seed=options.seed,
        )
        layers = grid_layers(options.planner)
        # Sharing is instant here, so every robot's grid equals the team grid at all times
        # (tests/missions check it) and one reward cache can serve every planner: the same
        # rewards each robot would compute on its own, computed once.
        self._shared_surface = None
        if options.planner in ("angle", "occupancy"):
            o = options.planner_options
            self._shared_surface = RewardSurface.for_grid(
                world.geometry, o.beams, o.model, o.beam_subset
            )
        self.robots = [
            RobotState(i, xy, AngleGrid(world.geometry, layers), self._planner(), trajectory=[xy])
            for i, xy in enumerate(self.starts)
        ]
        self.team_grid = AngleGrid(world.geometry, layers)
        self.captures: list[Capture] = []
        self.decisions: list[Decision] = []
        self.panoramas: list[Panorama | None] = []
        self.bytes_shared = 0
        self.messages = 0

    def _planner(self):
        name = self.options.planner
        if self._shared_surface is not None:
            return CsqmiPlanner(self.options.planner_options, self._shared_surface)
        # The augmented baseline drives like frontier; its panoramas are placed afterwards.
        return make_planner(
            "frontier" if name == "augmented-frontier" else name, self.options.planner_options
        )

    def _broadcast(self, payload: bytes) -> None:
        self.bytes_shared += len(payload)
        self.messages += 1

    def _capture(self, robot: RobotState) -> Capture:
        z_max = self.options.planner_options.model.z_max_m
        obs: Observation = self.sensor.observe(*robot.xy, robot.yaw)
        robot.t += self.options.capture_seconds
        index = sum(c.robot == robot.index for c in self.captures)
        capture = Capture(robot.index, index, *robot.xy, robot.yaw, robot.t)
        self.captures.append(capture)
        self.panoramas.append(obs.panorama)
        update = robot.grid.panorama_update(
            *robot.xy, robot.yaw, obs.angles_rad, obs.ranges_m, z_max
        )
        robot.planner.observe(robot.grid.apply(update))
        self.team_grid.apply(update)
        if len(self.robots) > 1:
            # Teammates merge the patch: the same bytes they would receive over the radio.
            self._broadcast(serialize_patch(update))
            for other in self.robots:
                if other is not robot:
                    changed = other.grid.apply(update)
                    if self._shared_surface is None:
                        other.planner.observe(changed)
                    other.replan = other.stopped is not None
        return capture

    def _plan(self, robot: RobotState) -> Decision:
        others = tuple(r.goal for r in self.robots if r is not robot and r.goal is not None)
        captures = tuple((c.x, c.y) for c in self.captures)
        decision = robot.planner.plan(
            PlanRequest(robot.grid, robot.xy, others, captures, robot.index)
        )
        self.decisions.append(decision)
        if decision.goal_xy is None:
            robot.goal = None
            robot.stopped = decision.termination
            return decision
        robot.goal = decision.goal_xy
        robot.stopped = None
        if len(self.robots) > 1:
            self._broadcast(json.dumps({"robot": robot.index, "goal": robot.goal}).encode())
        return decision

    def _drive(self, robot: RobotState, decision: Decision) -> None:
        path = decision.path_xy
        length = float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0
        robot.travelled_m += length
        robot.trajectory.extend(map(tuple, path[1:].tolist()))
        robot.t += length / self.options.speed_mps
        if len(path) > 1:
            dx, dy = path[-1] - path[-2]
            robot.yaw = math.atan2(dy, dx)
        robot.xy = tuple(decision.goal_xy)

    def _budget_left(self) -> bool:
        budget = self.options.max_panoramas
        return budget is None or len(self.captures) < budget

    def run(self, progress: ProgressFn | None = None) -> MissionResult:
        started = time.perf_counter()
        events = [(0.0, r.index) for r in self.robots]
        heapq.heapify(events)
        termination = ALL_IDLE
        while events:
            if not self._budget_left():
                termination = BUDGET_REACHED
                break
            _, i = heapq.heappop(events)
            robot = self.robots[i]
            capture = self._capture(robot)
            if progress:
                progress(capture)
            self._schedule(robot, events)
            for other in self.robots:
                if other.replan and other is not robot:
                    other.replan = False
                    other.t = max(other.t, robot.t)
                    self._schedule(other, events)
        if not self._budget_left():
            # The budget's last capture skips planning, which can also empty the queue.
            termination = BUDGET_REACHED
        elif termination == ALL_IDLE:
            reasons = sorted({r.stopped for r in self.robots if r.stopped})
            termination = "; ".join(reasons) if reasons else ALL_IDLE
        return MissionResult(
            self.world,
            self.options,
            self.starts,
            self.captures,
            self.decisions,
            self.panoramas,
            self.team_grid,
            self.robots,
            termination,
            self.bytes_shared,
            self.messages,
            time.perf_counter() - started,
        )

    def _schedule(self, robot: RobotState, events: list) -> None:
        if not self._budget_left():
            return
        decision = self._plan(robot)
        if decision.goal_xy is not None:
            self._drive(robot, decision)
            heapq.heappush(events, (robot.t, robot.index))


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
