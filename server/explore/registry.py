"""The planner registry: every planner's name, grid, where it can run and the options it reads.

The CLI's choices, the API schema, the evaluation's tables, the viewer and the docs all
read this one table, so a planner is named in one place.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from server.explore.planners import (
    AugmentedFrontierPlanner,
    CsqmiPlanner,
    FrontierPlanner,
    Planner,
    PlannerOptions,
)
from server.explore.reward import RewardSurface

_CSQMI_OPTIONS = (
    "robot_radius_m",
    "candidate_stride",
    "candidates",
    "cost",
    "speed_mps",
    "drive_weight",
    "capture_s",
    "cost_offset_m",
    "exclusion_radius_m",
    "capture_spacing_m",
    "min_reward",
    "refine_reward",
    "refine_poor_reward",
    "refine_poor_share",
    "refine_poor_min_m",
    "refine_full_share",
    "refine_full_reward",
    "refine_order",
    "refine_pool",
    "refine_min_lift",
    "refine_budget",
    "refine_budget_share",
    "refine_drive_weight",
    "refine_walls",
    "refine_while_exploring",
    "explore_reward",
    "explore_first",
    "explore_nearest",
    "leave_weight",
    "explore_near_margin",
    "explore_rich_margin",
    "refine_margin",
    "team_regions",
    "tour_stops",
    "tour_while_exploring",
    "explore_order",
    "explore_order_by",
    "explore_collapsed",
    "explore_views",
    "explore_range_m",
    "opaque_walls",
    "frontier_reach_m",
    "beams",
    "beam_subset",
    "model",
    "frontier_min_size",
    "snap_radius_m",
)
_FRONTIER_OPTIONS = (
    "robot_radius_m",
    "cost_offset_m",
    "exclusion_radius_m",
    "capture_spacing_m",
    "frontier_min_size",
    "snap_radius_m",
)


@dataclass(frozen=True)
class PlannerSpec:
    """One planner as users and the mission layer see it."""

    name: str
    """The CLI and API name."""
    label: str
    """Its name in reports and tables."""
    short: str
    """Its name in figure legends."""
    layers: int
    """Angle layers of the grid it plans on: 4 (angle grid) or 1 (occupancy grid)."""
    drives_as: str
    """The planner whose goals the robots drive to (augmented frontier drives as frontier)."""
    live: bool
    """Whether the server can run it with robots; else it needs a finished run first."""
    option_names: tuple[str, ...]
    """The PlannerOptions fields it reads."""
    rewards: bool
    """Whether it scores candidates by CSQMI (and so can share a reward cache)."""
    summary: str
    factory: Callable[[PlannerOptions], Planner]
    not_live_reason: str = ""
    defaults: tuple[tuple[str, object], ...] = ()
    """PlannerOptions this planner sets differently from the class defaults."""
    in_benchmark: bool = True
    """Whether `vantage benchmark` runs it by default."""
    run_cost: float = 1.0
    """Its run time relative to the angle planner's, so the benchmark queues long runs first."""

    def options(self, **overrides) -> PlannerOptions:
        """This planner's default options, with `overrides`."""
        return replace(PlannerOptions(), **dict(self.defaults), **overrides)

    def make(
        self, options: PlannerOptions | None = None, surface: RewardSurface | None = None
    ) -> Planner:
        """The planner; `surface` is a reward cache to share (CSQMI planners only)."""
        options = options or self.options()
        if surface is not None and self.rewards:
            return self.factory(options, surface)
        return self.factory(options)


PLANNERS: dict[str, PlannerSpec] = {
    spec.name: spec
    for spec in (
        PlannerSpec(
            "angle",
            "angle-aware",
            "angle",
            4,
            "angle",
            True,
            _CSQMI_OPTIONS,
            True,
            "CSQMI on the 4-layer angle grid per second of mission time: explores while "
            "frontiers remain, then refines views of known walls (known walls stopping its "
            "beams) while one is worth "
            "refine_reward, or a lower bar while the known walls are poorly imaged, "
            "taking the view that images the most poorly imaged known wall per second",
            CsqmiPlanner,
        ),
        PlannerSpec(
            "occupancy",
            "occupancy CSQMI",
            "occupancy",
            1,
            "occupancy",
            True,
            _CSQMI_OPTIONS,
            True,
            "the angle planner on a one-layer occupancy grid (the angle grid's ablation)",
            CsqmiPlanner,
        ),
        PlannerSpec(
            "frontier",
            "frontier",
            "frontier",
            4,
            "frontier",
            True,
            _FRONTIER_OPTIONS,
            False,
            "Yamauchi's nearest reachable frontier, a panorama at each goal",
            FrontierPlanner,
            run_cost=0.15,
        ),
        PlannerSpec(
            "augmented-frontier",
            "augmented frontier",
            "aug. frontier",
            4,
            "frontier",
            False,
            _FRONTIER_OPTIONS,
            False,
            "the frontier path with as many panoramas as the angle run, evenly spaced",
            AugmentedFrontierPlanner,
            "augmented-frontier places its panoramas after a finished frontier run, so it "
            "cannot run live; use `vantage explore --planner augmented-frontier`",
            run_cost=0.2,
        ),
        PlannerSpec(
            "paper",
            "paper's eq. 8",
            "eq. 8",
            4,
            "paper",
            True,
            _CSQMI_OPTIONS,
            True,
            "the paper's selection: CSQMI on the angle grid / (path length + 0.5 m); refines "
            "only once no frontier is left, while a view is worth 150 nats",
            CsqmiPlanner,
            defaults=(
                ("cost", "path"),
                ("refine_reward", 150.0),
                ("refine_poor_reward", None),
                ("refine_full_share", None),
                ("refine_order", "csqmi"),
                ("refine_while_exploring", False),
                ("explore_first", False),
                ("explore_collapsed", False),
                ("opaque_walls", False),
            ),
            in_benchmark=False,
        ),
    )
}
PLANNER_NAMES: tuple[str, ...] = tuple(PLANNERS)
BENCHMARK_PLANNERS: tuple[str, ...] = tuple(n for n, spec in PLANNERS.items() if spec.in_benchmark)
LIVE_PLANNERS: tuple[str, ...] = tuple(name for name, spec in PLANNERS.items() if spec.live)
DEFAULT_PLANNER = "angle"


def planner_spec(name: str) -> PlannerSpec:
    """The planner called `name`; ValueError naming the choices when there is none."""
    spec = PLANNERS.get(name)
    if spec is None:
        raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(PLANNER_NAMES)}")
    return spec


def live_planner_spec(name: str) -> PlannerSpec:
    """A planner the server can run; ValueError saying why not otherwise."""
    spec = planner_spec(name)
    if not spec.live:
        raise ValueError(spec.not_live_reason)
    return spec


def make_planner(name: str, options: PlannerOptions | None = None) -> Planner:
    """A planner by its CLI / API name."""
    return planner_spec(name).make(options)


def grid_layers(planner_name: str) -> int:
    """The grid a planner plans on: angle grid (4 layers) or plain occupancy (1)."""
    return planner_spec(planner_name).layers
