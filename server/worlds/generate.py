"""Procedural floor plans written as ROS maps: offices, corridor networks, halls, curved
walls and cluttered rooms, so no planner setting is tuned to a handful of real maps.

A plan is drawn on a 0.05 m grid whose building footprint starts solid: rooms and
corridors are carved out, walls (0.1-0.2 m), pillars and furniture drawn back in. The
map frame's origin is the footprint's lower-left corner. Then every free cell a robot of
radius 0.2 m cannot reach from the main region, or come within POCKET_REACH_M of, is
filled (pockets behind furniture, slivers at acute corners), so the whole plan is one
region; solid cells within OUTER_WALL_M of free space are OCCUPIED, the rest UNKNOWN
(outside the building and inside thick blocks, as a real scan leaves them). The starts
are default_starts on the finished plan, written to the YAML's `starts` key.

Deterministic: numpy's default_rng(seed) draws the whole plan, so a seed and a kind give
byte-identical files; `mixed` draws the kind from the seed, and `mixed` with seed N is
the same plan, and the same file `<kind>-N`, as that kind with seed N.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from server.explore.distance import distance_to_mask_cells
from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry
from server.worlds.plan_canvas import MARGIN_CELLS, RES_M, Canvas, Door
from server.worlds.plan_kinds import DRAW
from server.worlds.rosmap import write_map
from server.worlds.starts import (
    DEFAULT_ROBOT_RADIUS_M,
    default_starts,
    label_regions,
    traversable_of,
)

KINDS = ("office", "corridors", "hall", "curved", "clutter")
MIXED = "mixed"
KIND_CHOICES = (*KINDS, MIXED)
# Free area a plan must have, m2: big enough to need planning, small enough that a
# benchmark exploring ten of them many times stays fast. Off-range drafts are redrawn.
MIN_FREE_M2 = 85.0
MAX_FREE_M2 = 240.0
MAX_DRAFTS = 20
OUTER_WALL_M = 0.15
# A free cell farther than this from every cell the robot can stand on in the main
# region is a pocket: the robot's body cannot get there (0.2 m radius + a corner's slack).
POCKET_REACH_M = 0.35
__all__ = ["MARGIN_CELLS", "RES_M", "Door"]  # re-exported: where a plan's grid is defined

# The kind a `mixed` seed gets comes from its own stream, so that the kind drawn does
# not correlate with the first numbers the plan itself draws from default_rng(seed).
MIXED_STREAM = 0x6B696E64

BENCHMARK_PLANS = tuple((kind, seed) for seed in (1, 2) for kind in KINDS)
"""The benchmark's generated set, (kind, seed): two of each kind, the kinds interleaved so
that any prefix of five or more holds every kind."""


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """One generated plan. solid: bool (rows, cols); states: int8 (rows, cols) FREE /
    OCCUPIED / UNKNOWN, row 0 at the bottom; furniture: bool (rows, cols), the solid cells
    that are furniture, pillars or partitions rather than walls (for pictures); starts:
    (x, y) metres, map frame; doors: the openings cut in walls."""

    kind: str
    seed: int
    geometry: GridGeometry
    solid: np.ndarray
    states: np.ndarray
    furniture: np.ndarray
    starts: tuple[tuple[float, float], ...]
    doors: tuple[Door, ...]

    @property
    def name(self) -> str:
        return f"{self.kind}-{self.seed}"

    @property
    def free_area_m2(self) -> float:
        return float(np.count_nonzero(~self.solid)) * self.geometry.resolution_m**2


def resolve_kind(seed: int, kind: str = MIXED) -> str:
    """The kind a plan gets: `kind` itself, or for `mixed` one drawn from the seed."""
    if kind == MIXED:
        return KINDS[int(np.random.default_rng([seed, MIXED_STREAM]).integers(len(KINDS)))]
    if kind not in KINDS:
        raise ValueError(f"unknown plan kind '{kind}'; the kinds are {', '.join(KIND_CHOICES)}")
    return kind


def generate_plan(seed: int, kind: str = MIXED) -> FloorPlan:
    """The plan of that kind and seed (seed >= 0); ValueError for a bad seed or kind."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    kind = resolve_kind(int(seed), kind)
    rng = np.random.default_rng(int(seed))
    for _ in range(MAX_DRAFTS):
        canvas = DRAW[kind](rng)
        solid = _drop_pockets(canvas.solid)
        if solid is None:
            continue
        area = float(np.count_nonzero(~solid)) * RES_M**2
        if MIN_FREE_M2 <= area <= MAX_FREE_M2:
            return _finish(kind, int(seed), canvas, solid)
    raise RuntimeError(f"no {kind} plan of {MIN_FREE_M2}-{MAX_FREE_M2} m2 for seed {seed}")


def plan_files(plan: FloorPlan) -> dict[str, bytes]:
    """The map_server pair as bytes: {"<name>.yaml": ..., "<name>.pgm": ...}."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{plan.name}.yaml"
        write_map(path, plan.states, plan.geometry, starts=plan.starts)
        return {p.name: p.read_bytes() for p in (path, path.with_suffix(".pgm"))}


def write_plan(plan: FloorPlan, out_dir: str | Path) -> Path:
    """Write the plan's pair into out_dir (made if missing), leaving identical files alone;
    returns the YAML's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name, data in plan_files(plan).items():
        target = out / name
        if not (target.is_file() and target.read_bytes() == data):
            target.write_bytes(data)
    return out / f"{plan.name}.yaml"


def generated_set(root: str | Path, count: int = len(BENCHMARK_PLANS)) -> list[Path]:
    """The benchmark's generated plans (the first `count` of BENCHMARK_PLANS) written into
    root, files already there and identical kept as they are; their YAML paths in order."""
    if not 1 <= count <= len(BENCHMARK_PLANS):
        raise ValueError(f"count must be 1..{len(BENCHMARK_PLANS)}, got {count}")
    return [write_plan(generate_plan(seed, kind), root) for kind, seed in BENCHMARK_PLANS[:count]]


# --- finishing a plan ---


def _drop_pockets(solid: np.ndarray) -> np.ndarray | None:
    """solid with every pocket filled (see the module doc), or None when nothing is left."""
    reach_cells = POCKET_REACH_M / RES_M
    for _ in range(6):
        traversable = traversable_of(solid, DEFAULT_ROBOT_RADIUS_M, RES_M)
        labels, n = label_regions(traversable)
        if n == 0:
            return None
        main = labels == int(np.argmax(np.bincount(labels[labels >= 0])))
        keep = ~solid & (distance_to_mask_cells(main) <= reach_cells)
        kept, _ = label_regions(keep)
        anchor = tuple(np.argwhere(main)[0])
        out = kept != kept[anchor]
        if n == 1 and (out == solid).all():
            return solid
        solid = out
    return solid


def _finish(kind: str, seed: int, canvas: Canvas, solid: np.ndarray) -> FloorPlan:
    geometry = canvas.geometry
    near_free = distance_to_mask_cells(~solid) <= OUTER_WALL_M / RES_M + 1e-9
    states = np.where(solid, np.where(near_free, OCCUPIED, UNKNOWN), FREE).astype(np.int8)
    doors = []
    for door in canvas.doors:
        r, c = geometry.cell_of_point(door.x_m, door.y_m)
        if not solid[r, c]:
            doors.append(door)
    starts = default_starts(solid, geometry)
    furniture = canvas.furniture & solid
    return FloorPlan(kind, seed, geometry, solid, states, furniture, starts, tuple(doors))
