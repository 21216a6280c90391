"""What a planning step takes and gives back: the planner options, the request, the scored
candidates and the decision record, and the reasons a planner stops."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from server.explore.beams import BEAM_SUBSETS
from server.explore.csqmi import BeamModel
from server.explore.grid import AngleGrid

# Termination reasons a planner can give; the mission layer adds its own (budget, stop).
NO_REACHABLE_CANDIDATE = "no reachable candidate"
EXPLORED = "best reward below threshold"
LIFTS_LITTLE = "refining views lift little"
REFINE_BUDGET_SPENT = "refining budget spent"
NO_FRONTIER = "no reachable frontier"
ROBOT_BLOCKED = "robot is not on traversable ground"


COSTS = {"time": "s", "path": "m"}
"""The candidate costs a planner can divide by, and their units."""
REFINE_ORDERS = ("pixels", "csqmi")
"""How refining candidates can be ranked (PlannerOptions.refine_order)."""
REFINE_WALLS = ("seen", "all")
"""Which known wall faces refine_order "pixels" counts (PlannerOptions.refine_walls)."""
CANDIDATE_SETS = ("grid", "skeleton")
"""Where candidate poses lie (PlannerOptions.candidates)."""
EXPLORE_ORDERS = ("reward", "drive", "reward-then-drive")
"""How explore_order orders its views (PlannerOptions.explore_order_by)."""


@dataclass(frozen=True)
class PlannerOptions:
    """Planner settings (metres, seconds, nats). Each planner's defaults are in the registry."""

    robot_radius_m: float = 0.2
    """The robot's clearance: candidates and paths keep it from known walls."""
    candidate_stride: int = 4
    """Candidate poses every this many cells along rows and columns."""
    candidates: str = "grid"
    """Where candidate poses lie, besides every open frontier's goal: "grid", every
    candidate_stride-th traversable cell; "skeleton", the traversable space's centre lines
    (server/explore/planning.py: skeleton_cells), one per candidate_stride square. Tried
    on the benchmark and the held-out plans: the curves did not move and frontier's share
    in frontier's time was met on fewer plans (docs/results.md), so the grid stays."""
    cost: str = "time"
    """What a candidate costs. "time" (the default planner): the mission time it takes,
    drive_weight x path / speed_mps + capture_s seconds; a panorama's own capture dominates
    a short hop, so a nearby candidate is not preferred for its nearness alone and the robot
    does not creep. "path" (the paper's eq. 8): path length + cost_offset_m metres."""
    speed_mps: float = 0.5
    """The team's driving speed, for the mission-time cost."""
    drive_weight: float = 1.0
    """How many times a second of driving counts in the mission-time cost; 1: the mission
    time itself. 2 (the drive there and back, since a goal beyond a nearer worthwhile view
    leaves that view to be driven back to later) was tried and not kept: on the benchmark
    it met as many targets (76 of 86), with a mean share over the time curve 0.11 pp lower
    and over the panorama curve 0.36 pp higher (docs/results.md)."""
    capture_s: float = 36.0
    """One panorama's capture (36 frames), for the mission-time cost."""
    cost_offset_m: float = 0.5
    """Added to every path length under the "path" cost, so the robot's own cell has a finite
    cost (eq. 8 divides by it)."""
    exclusion_radius_m: float = 1.0
    """Candidates this close to another robot's active goal are excluded."""
    capture_spacing_m: float = 1.0
    """Candidates this close to an earlier panorama of the team are excluded. A beam's CSQMI
    hardly depends on how much unknown space lies beyond the known free space it crosses, so
    without this the reward / cost ratio favours creeping a few centimetres past the last
    panorama's range."""
    min_reward: float = 10.0
    """A candidate within frontier_reach_m of an open frontier's goal (exploring) is worth a
    panorama at this reward (about 15 beams that each end in unseen space or an unseen side
    of a wall)."""
    refine_reward: float = 35.0
    """Every other candidate (refining: new perspectives on known walls) must be worth this
    much, scored with opaque_walls. 35 nats holds a mission to about 1.5x frontier's
    panoramas (docs/results.md); without opaque_walls the bar was 90, since most of such a
    view's reward was then the unknown space behind the known walls."""
    refine_poor_reward: float | None = 29.0
    """When no candidate is worth refine_reward, refining candidates worth this much are
    still taken while at least refine_poor_share of the team's known wall is imaged under
    20 px (its live quality map: server/missions/quality_map.py, read from the angle
    layers, so a one-layer grid never lowers the bar); None: no such bar. Open
    halls end with many walls seen only askew and refine on; corridors, whose walls are
    seen well, stop at refine_reward and keep their panorama count (docs/results.md).
    Without opaque_walls the bar was 75."""
    refine_poor_share: float = 0.14
    """The share of known wall segments seen under 20 px above which refine_poor_reward
    applies (chosen on the generated plans, checked on the held-out ones)."""
    refine_poor_min_m: float = 0.0
    """Only known wall segments at least this long count in that share (m); 0: all, the
    fragments under 10 cm at a run's end or a slanted wall's step included. At 0.09, with
    refine_poor_share 0.005 and refine_poor_reward 20, willow's seen-share bound was met
    (10.7 % against 12.3 %) and hall-5's lost, the halls' lower bar coming from the count
    (docs/results.md, "The same night: willow's seen share")."""
    refine_full_share: float | None = 0.005
    """When no candidate is worth refine_reward, nor refine_poor_reward by the count above,
    refining candidates worth refine_full_reward are still taken while at least this share
    of the full known wall segments (10 cm ones, quality_map.FULL_SEGMENT_M) is imaged under
    20 px; None: off. The count reads the fragments at a run's end or a slanted wall's step
    as poorly imaged: it puts willow below the open halls, where the truth has it two to
    four times theirs, and the full segments' share is the one reading higher on willow. On
    the 44 plans of docs/results.md this bar met willow's seen-share bound (10.7 % against
    12.3 %; 13.4 % without it) and moved only small_house and clutter-3 besides ("The same
    night: willow's seen share")."""
    refine_full_reward: float = 20.0
    """The bar refine_full_share lowers refining to."""
    refine_while_exploring: bool = True
    """False is the paper code's rule: refine_reward applies only once no reachable frontier
    is left, and min_reward to every candidate before (a frontier pose in a narrow corridor
    scores no more than a pose that sees old walls anew, so one threshold could not tell
    "explored" from "refining"). That rule lets a team refine at min_reward for as long as
    any frontier remains anywhere."""
    frontier_reach_m: float = 1.0
    """How close to an open frontier's goal a candidate explores."""
    explore_reward: float | None = None
    """A candidate whose reward on the grid's collapsed view (the unknown space it would map)
    reaches this explores too, wherever it lies; None: only candidates near a frontier's goal
    explore. A frontier's goal is one snapped cell per frontier group, so a pose that looks
    down an unmapped corridor from its side is otherwise counted as refining."""
    explore_nearest: int | None = None
    """Only the open frontiers this many nearest the robot (by path) count for exploring;
    None: every open frontier. Aimed at the drive (exploring by CSQMI per second drives
    back for what it left). Tried at 2 and 3 on the held-out plans and not kept: the
    drive to frontier's final share fell (1.16 x frontier's at 2, against 1.34 x), but
    against today's one-layer baseline the every-budget gap was met on 4 and 5 of 20
    plans instead of 17 (docs/results.md, "A later round (2026-12-24, morning)")."""
    leave_weight: float | None = None
    """While exploring, a candidate's cost also counts this many times the extra drive back
    to the nearest open frontier's best candidate that going there leaves behind (its path
    from the candidate less its path from the robot, when positive); None: not counted.
    Aimed at the drive: exploring by CSQMI per second picks the richest frontier and drives
    back later for the near one it left. Tried at 0.5 and 1 on the held-out plans and not
    kept: the time target gained one plan of 20, and against today's one-layer baseline
    the every-budget gap was lost on 5 and 7 more plans (docs/results.md, "A later round
    (2026-12-24, noon)")."""
    explore_near_margin: float | None = None
    """While exploring, the cheapest exploring candidate whose reward / cost is within this
    share of the best one's is chosen (0.1: within 10 %); None: the best. Aimed at the
    drive between exploring panoramas, at most this share of CSQMI per second given up per
    decision. Tried and not kept: at 0.1 (the held-out plans) the drive fell most of any
    setting but the mean curve rose 0.7 pp; at 0.03 the time target gained three plans of
    the held-out twenty, but over all 44 plans only 3 seeds of 132, all on those twenty,
    and the curves were 0.1-0.25 pp higher on every set (docs/results.md, "A later round
    (2026-12-24, afternoon)"); on ten fresh plans it gained nothing ("A fresh check
    (2026-12-25)")."""
    explore_rich_margin: float | None = None
    """While exploring, the cheapest exploring candidate whose reward is at least (1 - this)
    x the chosen one's (the best by reward / cost) is taken instead; None: the best. Aimed
    at the order of the views rather than at the views: the same views taken in the
    shortest order would meet the time target in 96 of 126 one-robot seeds instead of 63
    (examples/11_order_oracle.py), and unlike explore_near_margin this never trades a
    view's reward beyond the margin for a shorter drive. Tried and not kept: at 0.1 it
    lowered both mean curves on the held-out plans it was chosen on and met the time
    target on 2 more of them, but on the other 24 plans it raised both curves and gained
    no seed (docs/results.md, "A later round (2026-12-24, evening)")."""
    explore_first: bool = True
    """While a candidate that explores is eligible, the best of those is chosen and refining
    waits. A new room shows more unseen wall per panorama than a new view of a known wall, so
    a mission stopped early has imaged more of the building; the refinement that follows
    images the walls exploration saw only from afar or askew."""
    refine_margin: float | None = None
    """While exploring, a refining candidate still competes when its reward / cost is at
    least this many times the best exploring candidate's; None: explore_first holds every
    refining candidate back while any exploring candidate is eligible. A frontier-near pose
    in a narrow corridor may be worth a fraction of a view a metre or two further on."""
    refine_order: str = "pixels"
    """How eligible refining candidates are ranked: "pixels", the known wall segments under
    20 px each would image at 20 px or more (the metric's geometry on the team's map,
    server/missions/quality_map.py), per cost, among the refine_pool best by reward / cost;
    or "csqmi", reward / cost (eq. 8). CSQMI still decides which candidates are worth a
    panorama; the pixels pick the one that images the most poorly imaged wall per second.
    A one-layer grid cannot tell which side of a wall was seen, so it keeps "csqmi"."""
    refine_pool: int = 40
    """How many refining candidates refine_order "pixels" scores."""
    refine_drive_weight: float | None = None
    """With refine_order "pixels" and the "time" cost, the refining view's wall lift is
    divided by a cost in which each second of driving counts this many times; None: as
    the mission time (drive_weight). Refining by lift per second hops across the building,
    since a panorama's 36 s dwarfs most drives. Tried at 3 and 8 on the held-out plans and
    not kept: at most one plan more met the time target, the curves within 0.04 pp
    (docs/results.md, "A later round (2026-12-24, noon)")."""
    refine_min_lift: int | None = None
    """With refine_order "pixels", refining stops once no candidate of the pool would lift
    this many known wall segments to 20 px; None: CSQMI alone decides when it stops. Tried
    at 3 on the benchmark and the held-out plans: it gained three end targets (two of them
    corridor panorama bounds) and lost three, with the curves a little worse
    (docs/results.md; examples/05_refine_lift_bar.py checks bars offline), so it is off."""
    refine_budget: float | None = None
    """Refining stops once the team's refining panoramas reach this many times its
    exploring ones (a robot's first panorama, where it starts, counts as exploring); None:
    no such budget. A cap on what refining may add to the mission, in the unit an operator
    budgets in: at 0.75, a mission refines for at most three panoramas of every four it
    explored with. Tried at 0.75 on 64 plans, with and without refine_budget_share 0.08:
    every panorama bound met (64 against 60), the gaps and the time target unmoved, but the
    final seen share 0.2-0.4 pp higher (0.5-0.9 without the share bar) and the hallway's
    bound below augmented frontier lost, so it is off (docs/results.md)."""
    refine_budget_share: float | None = None
    """With refine_budget: the budget applies only while less than this share of the team's
    known wall segments is seen under 20 px (the count refine_poor_share reads), so it stops
    a team whose walls read well imaged, not one that still images them poorly; None: the
    budget applies whatever the walls read. No share is known on a one-layer grid, so there
    the budget never applies."""
    refine_walls: str = "seen"
    """Which known wall faces refine_order "pixels" counts: "seen", the faces whose side a
    robot has seen (the live quality map's walls); "all", every face between a known wall
    and the known free space reachable from the captures, an unseen side included (the
    metric counts it, as unseen). "all" with every eligible candidate scored (refine_pool
    100000) was tried and not kept: on 44 plans, 3 more reached frontier's share in
    frontier's time and one more met its panorama bound, but the mean shares over the curves
    hardly moved (+0.08 pp by panoramas, -0.14 pp by time) and the corridor plans took more
    panoramas (docs/results.md)."""
    tour_stops: int = 1
    """Look this many stops ahead (at most 5): the goal is the first stop of the ordered
    visit to up to tour_stops of the best eligible candidates (by reward / cost) with the
    highest total reward per total mission time; 1: the single best ratio (eq. 8)."""
    tour_while_exploring: bool = True
    """Whether tour_stops applies while exploring too; False: only once the best candidate
    refines, so exploration goes as with one stop."""
    explore_order: int = 1
    """While exploring, look this many exploring views ahead (at most 6): the best by reward
    / cost, as eq. 8 takes it, then the next best, each more than two frontier reaches from
    those before (about one view a frontier); the goal is the first of the order through
    them that takes their reward soonest (the least sum of reward x the mission time at
    which each capture ends), planned again at every decision. 1: the best alone. Aimed at
    the order of the views, not at the views: every open frontier is explored in the end.
    Tried at 3-5 on the held-out plans and at 3 on all 44, and not kept: at 3 the time target
    was met on 26 plans instead of 22 and in 68 seeds instead of 64, with the mean curve by
    time 0.19 pp lower and by panoramas 0.15 pp higher, but on the 24 plans it was not
    chosen on it gained one plan and two seeds (docs/results.md, "A later round (2026-12-24,
    night)"). Against the default's own baselines it meets the every-budget gap on 24 of
    the 44 plans instead of 40, and on ten fresh plans on 5 instead of 8, while gaining 2
    time plans there ("A fresh check (2026-12-25)")."""
    explore_order_by: str = "reward"
    """How explore_order orders its views: "reward", the order that takes their reward
    soonest; "drive", the shortest open drive through them. "drive" met the time target on
    30 of 44 plans (79 seeds) where the default meets it on 22 (64), and on the plans it was
    not chosen on too, but it takes the poorer near views first: the every-budget gap was
    met on 35 plans instead of 40 and the mean curves were 1.2 pp higher by panoramas and
    0.4 pp by time (docs/results.md, "A later round (2026-12-24, night)").
    "reward-then-drive": by reward while the pool holds more views than explore_order, and
    the last ones, which must all be taken, in the shortest drive. At 3 it met the time
    target on 27 of 44 plans (72 seeds), 12 of them on the twenty it was chosen on, with the
    mean curve by panoramas higher on every set, +0.42 pp over the 44 (docs/results.md, "A
    later round (2026-12-24, late night)")."""
    explore_collapsed: bool = True
    """Exploring candidates are scored on the grid's collapsed view (p = max over layers), as
    a one-layer grid would score them; the angle layers score the refining candidates. Scored
    on the layers, a pose that sees known walls from new sides outranks one that sees a new
    room, which images fewer new walls; on a one-layer grid this changes nothing."""
    explore_views: float | None = None
    """With explore_collapsed, an exploring candidate's reward also counts this share of
    what the angle layers add to it: its reward on the layers (opaque_walls as set) less its
    collapsed reward, when positive; None: nothing. An exploring pose that also sees known
    walls from new sides then ranks higher. Tried at 0.5 on the held-out plans
    and not kept: the curves did not move and the every-budget gap was met on four plans fewer
    (docs/results.md, "A later round (2026-12-24, noon)")."""
    opaque_walls: bool = True
    """Refining candidates are scored on the grid's opaque_probabilities: a predicted beam
    stops at a known wall even on a side a grazing beam once crossed as free, instead of
    counting the unknown space behind the wall (a wall's inside, the building's outside),
    which no view can map. False: the layers as they are (SPEC 1.1), with the refine bars
    at 90 / 75 nats, as before 2026-12-24. A third of the known wall layers read free on
    the plans traced. At equal panoramas (the plain layers' bars raised to 100 / 83) the
    opaque layers leave fewer blind spots, with more end targets met and fewer time
    targets (docs/results.md, "This round (2026-12-24)")."""
    explore_range_m: float | None = None
    """Exploring candidates are scored as if the sensor reached only this far (metres; z_max
    of their beam model), so a view counts only the unknown space it would map near enough
    to image its walls well; None: the model's z_max. Refining candidates keep the model.
    Tried at 3 and 3.75 m on the held-out plans: which plans reached frontier's share in its
    time moved (9 and 6 of 20, against 10), the curves hardly did (docs/results.md)."""
    team_regions: float | None = None
    """A robot takes the best of its eligible candidates nearer to itself than to any
    teammate's goal (a Voronoi split of the building by where the team is headed) when that
    one's reward / cost is at least this share of the best candidate's; None: no split."""
    top_k: int = 10
    """Candidates kept in each decision record."""
    beams: int = 360
    """Beams of a predicted panorama (SPEC 1.2)."""
    beam_subset: str = "all"
    """Which beams count: "all", or the independent subset (server/explore/beams.py)."""
    model: BeamModel = field(default_factory=BeamModel)
    """The beam model: z_min, z_max, sigma (SPEC 1.2)."""
    frontier_min_size: int = 15
    """Frontier groups smaller than this many cells are ignored."""
    snap_radius_m: float = 2.0
    """A frontier group's centroid is snapped to a reachable cell within this distance."""
    start_snap_m: float = 0.5
    """A robot standing off traversable ground plans from the nearest such cell within this."""

    def __post_init__(self) -> None:
        if self.candidate_stride < 1:
            raise ValueError("candidate stride must be >= 1 cell")
        if self.robot_radius_m < 0 or self.cost_offset_m <= 0:
            raise ValueError("robot radius must be >= 0 and the cost offset > 0")
        if self.cost not in COSTS:
            raise ValueError(f"cost must be one of {', '.join(COSTS)}, got {self.cost!r}")
        if self.speed_mps <= 0 or self.capture_s <= 0:
            raise ValueError("speed and capture time must be positive")
        if not self.drive_weight > 0:
            raise ValueError(f"drive weight must be positive, got {self.drive_weight}")
        if self.refine_margin is not None and not self.refine_margin > 0:
            raise ValueError(f"refine margin must be positive, got {self.refine_margin}")
        if self.refine_poor_reward is not None and not self.refine_poor_reward > 0:
            raise ValueError(f"refine poor reward must be positive, got {self.refine_poor_reward}")
        if not 0 <= self.refine_poor_min_m <= 0.1:
            raise ValueError(f"refine poor min must be 0-0.1 m, got {self.refine_poor_min_m}")
        if not 0 <= self.refine_poor_share <= 1:
            raise ValueError(f"refine poor share must be 0-1, got {self.refine_poor_share}")
        if self.refine_full_share is not None and not 0 <= self.refine_full_share <= 1:
            raise ValueError(f"refine full share must be 0-1, got {self.refine_full_share}")
        if not self.refine_full_reward > 0:
            raise ValueError(f"refine full reward must be positive, got {self.refine_full_reward}")
        if self.explore_range_m is not None and not (
            self.model.z_min_m < self.explore_range_m <= self.model.z_max_m
        ):
            raise ValueError(
                f"explore range must lie in ({self.model.z_min_m:g}, {self.model.z_max_m:g}] m, "
                f"got {self.explore_range_m}"
            )
        if self.explore_near_margin is not None and not 0 <= self.explore_near_margin < 1:
            raise ValueError(
                f"explore near margin must be a share of 0-1, got {self.explore_near_margin}"
            )
        if self.explore_rich_margin is not None and not 0 <= self.explore_rich_margin < 1:
            raise ValueError(
                f"explore rich margin must be a share of 0-1, got {self.explore_rich_margin}"
            )
        if self.team_regions is not None and not 0 <= self.team_regions <= 1:
            raise ValueError(f"team regions must be a share of 0-1, got {self.team_regions}")
        if self.beam_subset not in BEAM_SUBSETS:
            raise ValueError(
                f"beam subset must be one of {', '.join(BEAM_SUBSETS)}, got {self.beam_subset!r}"
            )
        if self.refine_order not in REFINE_ORDERS:
            raise ValueError(
                f"refine order must be one of {', '.join(REFINE_ORDERS)}, got {self.refine_order!r}"
            )
        if self.refine_walls not in REFINE_WALLS:
            raise ValueError(
                f"refine walls must be one of {', '.join(REFINE_WALLS)}, got {self.refine_walls!r}"
            )
        if self.candidates not in CANDIDATE_SETS:
            raise ValueError(
                f"candidates must be one of {', '.join(CANDIDATE_SETS)}, got {self.candidates!r}"
            )
        if self.explore_nearest is not None and self.explore_nearest < 1:
            raise ValueError(f"explore nearest must be >= 1, got {self.explore_nearest}")
        if self.refine_pool < 1:
            raise ValueError(f"refine pool must be >= 1, got {self.refine_pool}")
        if self.refine_budget is not None and not self.refine_budget >= 0:
            raise ValueError(f"refine budget must be >= 0, got {self.refine_budget}")
        if self.refine_budget_share is not None and not 0 <= self.refine_budget_share <= 1:
            raise ValueError(f"refine budget share must be 0-1, got {self.refine_budget_share}")
        if self.refine_min_lift is not None and self.refine_min_lift < 1:
            raise ValueError(f"refine min lift must be >= 1, got {self.refine_min_lift}")
        if self.leave_weight is not None and self.leave_weight < 0:
            raise ValueError(f"leave weight must be >= 0, got {self.leave_weight}")
        if self.explore_views is not None and self.explore_views < 0:
            raise ValueError(f"explore views must be >= 0, got {self.explore_views}")
        if self.refine_drive_weight is not None and self.refine_drive_weight < 0:
            raise ValueError(f"refine drive weight must be >= 0, got {self.refine_drive_weight}")
        if not 1 <= self.tour_stops <= 5:
            raise ValueError(f"tour stops must be 1-5, got {self.tour_stops}")
        if self.explore_order_by not in EXPLORE_ORDERS:
            raise ValueError(
                f"explore order by must be one of {', '.join(EXPLORE_ORDERS)}, "
                f"got {self.explore_order_by!r}"
            )
        if not 1 <= self.explore_order <= 6:
            raise ValueError(f"explore order must be 1-6 views, got {self.explore_order}")

    @property
    def cost_unit(self) -> str:
        """The unit of candidates' costs: "s" (mission time) or "m" (path length)."""
        return COSTS[self.cost]

    def candidate_cost(self, path_m: np.ndarray) -> np.ndarray:
        """The cost of candidates `path_m` metres away, in cost_unit."""
        if self.cost == "time":
            return self.drive_weight * path_m / self.speed_mps + self.capture_s
        return path_m + self.cost_offset_m


PLAIN_LAYERS = {
    "opaque_walls": False,
    "refine_reward": 90.0,
    "refine_poor_reward": 75.0,
    "refine_full_share": None,
}
"""The angle planner's refining before 2026-12-24, on the plain layers at their bars
(`--set opaque_walls=false refine_reward=90 refine_poor_reward=75 refine_full_share=none`):
what the earlier rounds of docs/results.md measured."""


@dataclass(frozen=True)
class ScoredCandidate:
    """One candidate pose and why it ranked where it did."""

    x_m: float
    y_m: float
    reward: float
    cost: float
    """In the planner's cost unit (PlannerOptions.cost_unit)."""
    ratio: float
    excluded: bool = False

    def to_dict(self) -> dict:
        return {
            "x": round(self.x_m, 4),
            "y": round(self.y_m, 4),
            "reward": self.reward,
            "cost": self.cost,
            "ratio": self.ratio,
            "excluded": self.excluded,
        }


@dataclass(frozen=True)
class PlanRequest:
    """What a planner needs to choose one robot's next goal."""

    grid: AngleGrid
    robot_xy: tuple[float, float]
    other_goals: tuple[tuple[float, float], ...] = ()
    """Teammates' active goals."""
    captures: tuple[tuple[float, float], ...] = ()
    robot: int = 0
    failed_goals: tuple[tuple[float, float], ...] = ()
    """Goals this robot lately failed to reach: excluded as a teammate's goal is, but no
    teammate is headed there (team_regions reads other_goals only)."""
    poorly_imaged: Callable[[], float | None] | None = None
    """The share of the team's known wall segments seen under 20 px, asked for only when
    the planner would stop (refine_poor_reward); None, or a None answer: not known."""
    wall_gains: Callable[[np.ndarray], np.ndarray | None] | None = None
    """For candidate poses (k, 2): how many known wall segments under 20 px each would image
    at 20 px or more (refine_order "pixels"); None, or a None answer: not known."""
    full_poorly_imaged: Callable[[], float | None] | None = None
    """The same share among the full 10 cm segments only (refine_full_share)."""
    panoramas_by_phase: tuple[int, int] | None = None
    """The team's panoramas taken at exploring and at refining goals (refine_budget);
    None: not known."""


@dataclass(frozen=True)
class Decision:
    """The record of one planning step. goal_xy is None when the planner stops."""

    planner: str
    robot: int
    robot_xy: tuple[float, float]
    goal_xy: tuple[float, float] | None
    path_xy: np.ndarray  # (n, 2) metres, robot to goal; empty when stopping
    reward: float
    cost: float
    """In cost_unit: mission time (s) or path length (m)."""
    candidates: tuple[ScoredCandidate, ...]
    candidate_count: int
    excluded_count: int
    termination: str | None
    """Why the planner stopped (one of the reasons above), None with a goal."""
    seconds: dict[str, float]
    cost_unit: str = "m"
    phase: str | None = None
    """"explore" (the goal is near an open frontier) or "refine" (new views of known walls)."""
    threshold: float | None = None
    """The reward the goal had to reach (nats)."""
    stop_detail: str | None = None
    """The stop's numbers, e.g. "best candidate 31.2 nats < refine threshold 35 nats"."""
    lift: int | None = None
    """The known wall segments under 20 px the goal's view would image at 20 px or more,
    when refining candidates were ranked by it (refine_order "pixels")."""
    retry: bool = False
    """Whether goals this robot failed to reach were tried again because the planner stopped
    without them (the goal may lie near one of them)."""
    order_detail: str | None = None
    """Why the goal is not the best by reward / cost, when explore_order put another view
    first, e.g. "first of 3 exploring views in the order that takes their reward soonest;
    the best by reward / cost, at (4.2, 1.0) m, is view 2"."""
    choice_detail: str | None = None
    """Why the goal is not the listed candidate with the best reward / cost, when another
    rule chose it: frontier's nearest group, or an exploring view chosen while refining
    views that rank higher wait for the frontiers (explore_first)."""
    ground_detail: str | None = None
    """Why the robot planned at half its clearance (server/explore/ground.py), e.g. "shut in
    where it stands: no cell within 0.5 m is clear at 0.2 m clearance, so it plans at half
    that, for a goal clear at the full one"; None at the full clearance."""

    @property
    def ratio(self) -> float:
        return self.reward / self.cost if self.cost > 0 else 0.0

    @property
    def stop_reason(self) -> str | None:
        """termination with its numbers, when the planner stopped."""
        if self.termination is None or not self.stop_detail:
            return self.termination
        return f"{self.termination}: {self.stop_detail}"

    def to_dict(self) -> dict:
        return {
            "planner": self.planner,
            "robot": self.robot,
            "robot_xy": list(self.robot_xy),
            "goal": None if self.goal_xy is None else list(self.goal_xy),
            "path": np.round(self.path_xy, 4).tolist(),
            "reward": self.reward,
            "cost": self.cost,
            "cost_unit": self.cost_unit,
            "ratio": self.ratio,
            "phase": self.phase,
            "threshold": self.threshold,
            "candidates": [c.to_dict() for c in self.candidates],
            "candidate_count": self.candidate_count,
            "excluded_count": self.excluded_count,
            "termination": self.termination,
            "stop_detail": self.stop_detail,
            "lift": self.lift,
            "retry": self.retry,
            "order_detail": self.order_detail,
            "choice_detail": self.choice_detail,
            "ground_detail": self.ground_detail,
            "seconds": self.seconds,
        }
