"""What a planning step takes and gives back: the planner options, the request, the scored
candidates and the decision record, and the reasons a planner stops."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from server.explore.csqmi import BeamModel
from server.explore.grid import AngleGrid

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
