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

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from server.explore.distance import distance_to_mask_cells
from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry
from server.worlds.rosmap import write_map
from server.worlds.starts import (
    DEFAULT_ROBOT_RADIUS_M,
    default_starts,
    label_regions,
    traversable_of,
)

RES_M = 0.05
KINDS = ("office", "corridors", "hall", "curved", "clutter")
MIXED = "mixed"
KIND_CHOICES = (*KINDS, MIXED)
# Free area a plan must have, m2: big enough to need planning, small enough that a
# benchmark exploring ten of them many times stays fast. Off-range drafts are redrawn.
MIN_FREE_M2 = 85.0
MAX_FREE_M2 = 240.0
MAX_DRAFTS = 20
OUTER_WALL_M = 0.15
MARGIN_CELLS = 5  # the outer wall and a rim of unknown around the footprint
# A free cell farther than this from every cell the robot can stand on in the main
# region is a pocket: the robot's body cannot get there (0.2 m radius + a corner's slack).
POCKET_REACH_M = 0.35
CLEAR_M = 0.9  # the least gap beside furniture, pillars and partitions: a robot passes
DOOR_MIN_M = 0.85
# The kind a `mixed` seed gets comes from its own stream, so that the kind drawn does
# not correlate with the first numbers the plan itself draws from default_rng(seed).
MIXED_STREAM = 0x6B696E64

BENCHMARK_PLANS = tuple((kind, seed) for seed in (1, 2) for kind in KINDS)
"""The benchmark's generated set, (kind, seed): two of each kind, the kinds interleaved so
that any prefix of five or more holds every kind."""


@dataclass(frozen=True)
class Door:
    """An opening in a wall: its centre (metres, map frame), width, and the axis the opening
    runs along ("x": a gap in a wall running along x; "y"; or "arc" in a curved wall)."""

    x_m: float
    y_m: float
    width_m: float
    along: str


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


def _finish(kind: str, seed: int, canvas: _Canvas, solid: np.ndarray) -> FloorPlan:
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


# --- drawing ---


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A length drawn in [lo, hi], on the 0.05 m grid so walls keep exact thicknesses."""
    return round(round(rng.uniform(lo, hi) / RES_M) * RES_M, 2)


def _wall(rng: np.random.Generator) -> float:
    return float(rng.choice([0.1, 0.15, 0.2]))


class _Canvas:
    """A plan being drawn: the footprint [0, width) x [0, height) m starts solid; spaces are
    carved, walls and furniture added. A cell belongs to a shape when its centre does."""

    def __init__(self, width_m: float, height_m: float):
        cols = round(width_m / RES_M) + 2 * MARGIN_CELLS
        rows = round(height_m / RES_M) + 2 * MARGIN_CELLS
        origin = -MARGIN_CELLS * RES_M
        self.geometry = GridGeometry(origin, origin, RES_M, rows, cols)
        x, y = self.geometry.world_from_cell(np.arange(rows)[:, None], np.arange(cols)[None, :])
        self.x, self.y = np.broadcast_arrays(x, y)
        self.inside = self.box(0.0, 0.0, width_m, height_m)
        self.solid = np.ones((rows, cols), dtype=bool)
        self.furniture = np.zeros((rows, cols), dtype=bool)
        self.keep_out = np.zeros((rows, cols), dtype=bool)  # in front of doors
        self.doors: list[Door] = []

    def box(self, x0, y0, x1, y1) -> np.ndarray:
        # Edges snapped to cell boundaries: no cell centre sits on an edge, where float
        # noise would pick the side.
        x0, y0, x1, y1 = (round(v / RES_M) * RES_M for v in (x0, y0, x1, y1))
        return (self.x >= x0) & (self.x < x1) & (self.y >= y0) & (self.y < y1)

    def disc(self, cx, cy, r) -> np.ndarray:
        return (self.x - cx) ** 2 + (self.y - cy) ** 2 < r * r

    def annulus(self, cx, cy, r0, r1) -> np.ndarray:
        d2 = (self.x - cx) ** 2 + (self.y - cy) ** 2
        return (d2 >= r0 * r0) & (d2 < r1 * r1)

    def sector(self, cx, cy, a0, a1) -> np.ndarray:
        """Cells whose bearing from (cx, cy) lies in [a0, a1) radians, a1 - a0 <= 2 pi."""
        a = np.mod(np.arctan2(self.y - cy, self.x - cx) - a0, 2 * math.pi)
        return a < a1 - a0

    def carve(self, mask: np.ndarray) -> None:
        self.solid[mask & self.inside] = False

    def add(self, mask: np.ndarray) -> None:
        self.solid |= mask

    def furnish(self, mask: np.ndarray) -> None:
        self.solid |= mask
        self.furniture |= mask

    def is_free(self, mask: np.ndarray) -> bool:
        return not (self.solid & mask).any()

    def door(self, x0, y0, x1, y1, along: str) -> None:
        """Cut the opening box through a wall and keep furniture a metre clear of it."""
        self.carve(self.box(x0, y0, x1, y1))
        if along == "x":
            self.keep_out |= self.box(x0 - 0.3, y0 - 1.0, x1 + 0.3, y1 + 1.0)
        else:
            self.keep_out |= self.box(x0 - 1.0, y0 - 0.3, x1 + 1.0, y1 + 0.3)
        width = (x1 - x0) if along == "x" else (y1 - y0)
        centre = (round(float(x0 + x1) / 2, 3), round(float(y0 + y1) / 2, 3))
        self.doors.append(Door(*centre, round(float(width), 3), along))

    def place(self, x0, y0, x1, y1, touching: str = "", shape: str = "box") -> bool:
        """Add a piece of furniture if it keeps CLEAR_M to everything on every side but the
        walls it is set against (touching: any of "wesn"); whether it was placed."""
        item = self.box(x0, y0, x1, y1)
        if shape == "disc":
            item = self.disc((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2)
        g = {s: 0.0 if s in touching else CLEAR_M for s in "wesn"}
        around = self.box(x0 - g["w"], y0 - g["s"], x1 + g["e"], y1 + g["n"])
        if not self.is_free(around) or (item & self.keep_out).any():
            return False
        self.furnish(item)
        return True


def _split(rng, x0: float, x1: float, lo: float, hi: float, t: float) -> list[tuple[float, float]]:
    """[x0, x1) cut into spans of lo..hi m with walls of t between them."""
    spans, x = [], x0
    while x1 - x > hi:
        w = _u(rng, lo, hi)
        if x1 - (x + w + t) < lo:
            w = round(round((x1 - x - t) / 2 / RES_M) * RES_M, 2)
        spans.append((x, x + w))
        x = round(x + w + t, 2)
    spans.append((x, x1))
    return spans


def _spanning_edges(rng, nodes: list, edges: list, extra: int) -> list:
    """A random spanning tree of the graph (randomised Kruskal) and `extra` more edges."""
    parent = {n: n for n in nodes}

    def root(n):
        while parent[n] != n:
            n = parent[n]
        return n

    tree, rest = [], []
    for i in rng.permutation(len(edges)):
        a, b = edges[i]
        if root(a) != root(b):
            parent[root(a)] = root(b)
            tree.append(edges[i])
        else:
            rest.append(edges[i])
    return tree + rest[:extra]


def _office(rng) -> _Canvas:
    """Rooms on both sides of a corridor, each with a door onto it, some with a door to the
    next room, a desk in a far corner; sometimes a lobby across one end."""
    t = _wall(rng)
    width, corridor = _u(rng, 12.0, 17.0), _u(rng, 1.4, 2.0)
    depth_s, depth_n = _u(rng, 3.0, 4.5), _u(rng, 3.0, 4.5)
    height = round(depth_s + corridor + depth_n + 2 * t, 2)
    c = _Canvas(width, height)
    yc0, yc1 = round(depth_s + t, 2), round(depth_s + t + corridor, 2)
    c.carve(c.box(0, yc0, width, yc1))
    x_rooms = 0.0
    if rng.random() < 0.5:
        lobby = _u(rng, 3.0, 4.5)
        c.carve(c.box(0, 0, lobby, height))
        x_rooms = round(lobby + t, 2)
        if rng.random() < 0.5:
            c.place(0.0, 0.0, _u(rng, 1.2, 2.0), _u(rng, 0.6, 0.8), touching="ws")  # reception
    # Per side of the corridor: the rooms' y0, y1, the wall strip their doors cut, the far wall.
    bands = ((0.0, depth_s, (depth_s, yc0), "s"), (round(yc1 + t, 2), height, (yc1, yc1 + t), "n"))
    desks = []
    for y0, y1, (w0, w1), far in bands:
        rooms = _split(rng, x_rooms, width, 2.6, 4.5, t)
        desks += [(x0, x1, y0, y1, far) for x0, x1 in rooms]
        for i, (x0, x1) in enumerate(rooms):
            c.carve(c.box(x0, y0, x1, y1))
            dw = _u(rng, DOOR_MIN_M, 1.1)
            dx = _u(rng, x0 + 0.15, max(x0 + 0.15, x1 - 0.15 - dw))
            c.door(dx, w0, dx + dw, w1, "x")
            if i and rng.random() < 0.35:
                dw = _u(rng, DOOR_MIN_M, 1.0)
                dy = _u(rng, y0 + 0.3, y1 - 0.3 - dw)
                c.door(rooms[i - 1][1], dy, x0, dy + dw, "y")
    for x0, x1, y0, y1, far in desks:  # after every door, so none is blocked
        if rng.random() < 0.6:
            dw, dd = _u(rng, 1.2, 1.6), _u(rng, 0.6, 0.8)
            ys = (y0, y0 + dd) if far == "s" else (y1 - dd, y1)
            if rng.random() < 0.5:
                c.place(x0, ys[0], x0 + dw, ys[1], touching="w" + far)
            else:
                c.place(x1 - dw, ys[0], x1, ys[1], touching="e" + far)
    return c


def _corridors(rng) -> _Canvas:
    """A lattice of nodes joined by straight corridors of varied widths along a random
    spanning tree and a few loops; most dead ends open through a door into a room, and
    some junctions widen into small halls."""
    t = _wall(rng)
    nx, ny = (int(v) for v in rng.choice([(3, 4), (4, 3), (4, 4)]))
    xs = np.round(2.0 + np.cumsum([0.0] + [_u(rng, 3.6, 4.8) for _ in range(nx - 1)]), 2)
    ys = np.round(2.0 + np.cumsum([0.0] + [_u(rng, 3.6, 4.8) for _ in range(ny - 1)]), 2)
    c = _Canvas(round(xs[-1] + 2.0, 2), round(ys[-1] + 2.0, 2))
    nodes = [(i, j) for i in range(nx) for j in range(ny)]
    lattice = [((i, j), (i + 1, j)) for i in range(nx - 1) for j in range(ny)]
    lattice += [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    edges = _spanning_edges(rng, nodes, lattice, extra=int(rng.integers(1, 4)))
    width = {e: 2 * _u(rng, 0.6, 0.9) for e in edges}  # even cells: halves on the grid
    degree = {n: sum(n in e for e in edges) for n in nodes}
    room = {n: (_u(rng, 1.2, 1.6), _u(rng, 1.2, 1.6)) for n in nodes if degree[n] == 1}
    room = {n: h for n, h in room.items() if rng.random() < 0.8}
    for n, (hx, hy) in room.items():
        px, py = xs[n[0]], ys[n[1]]
        c.carve(c.box(px - hx, py - hy, px + hx, py + hy))
    for n in nodes:
        # A junction as wide as its widest corridor, so turns have no notch; some halls.
        h = max((w for e, w in width.items() if n in e), default=0.0) / 2
        if degree[n] > 1 and rng.random() < 0.2:
            h = _u(rng, 1.1, 1.4)
        if n not in room:
            c.carve(c.box(xs[n[0]] - h, ys[n[1]] - h, xs[n[0]] + h, ys[n[1]] + h))
    for (a, b), w in width.items():
        (ax, ay), (bx, by) = (xs[a[0]], ys[a[1]]), (xs[b[0]], ys[b[1]])
        x0, x1, y0, y1 = (
            min(ax, bx) - w / 2,
            max(ax, bx) + w / 2,
            min(ay, by) - w / 2,
            max(ay, by) + w / 2,
        )
        horizontal = ay == by
        dw = 2 * _u(rng, 0.45, min(0.6, w / 2))
        for n, low_end in ((a, True), (b, False)):  # a is the west / south end
            if n not in room:
                continue
            hx, hy = room[n]
            px, py = xs[n[0]], ys[n[1]]
            if horizontal and low_end:  # the room is west of the corridor
                x0 = px + hx + t
                c.door(px + hx, py - dw / 2, x0, py + dw / 2, "y")
            elif horizontal:
                x1 = px - hx - t
                c.door(x1, py - dw / 2, px - hx, py + dw / 2, "y")
            elif low_end:
                y0 = py + hy + t
                c.door(px - dw / 2, py + hy, px + dw / 2, y0, "x")
            else:
                y1 = py - hy - t
                c.door(px - dw / 2, y1, px + dw / 2, py - hy, "x")
        c.carve(c.box(x0, y0, x1, y1))
    return c


def _hall(rng) -> _Canvas:
    """A large open hall with a grid of pillars, free-standing and L-shaped partitions,
    and a room or two walled off in its corners."""
    t = _wall(rng)
    width, height = _u(rng, 12.0, 16.0), _u(rng, 9.0, 12.5)
    c = _Canvas(width, height)
    c.carve(c.inside)
    for corner in rng.permutation(4)[: int(rng.integers(1, 3))]:
        dx, dy, dw = _u(rng, 3.0, 4.5), _u(rng, 2.6, 3.5), _u(rng, 0.9, 1.2)
        east, north = bool(corner & 1), bool(corner & 2)

        def flip(x0, y0, x1, y1, east=east, north=north):
            if east:
                x0, x1 = width - x1, width - x0
            if north:
                y0, y1 = height - y1, height - y0
            return x0, y0, x1, y1

        c.add(c.box(*flip(0, dy, dx + t, dy + t)))
        c.add(c.box(*flip(dx, 0, dx + t, dy)))
        if rng.random() < 0.5:
            d0 = _u(rng, 0.3, dx - 0.3 - dw)
            c.door(*flip(d0, dy, d0 + dw, dy + t), "x")
        else:
            d0 = _u(rng, 0.3, dy - 0.3 - dw)
            c.door(*flip(dx, d0, dx + t, d0 + dw), "y")
    spacing, size, round_ = _u(rng, 3.0, 4.2), _u(rng, 0.4, 0.7), rng.random() < 0.5
    nx, ny = int((width - 3.6) // spacing) + 1, int((height - 3.6) // spacing) + 1
    for i in range(nx):  # a grid centred in the hall, 1.8 m or more from its walls
        for j in range(ny):
            px = (width - (nx - 1) * spacing) / 2 + i * spacing
            py = (height - (ny - 1) * spacing) / 2 + j * spacing
            x0, y0 = round(px - size / 2, 2), round(py - size / 2, 2)
            c.place(x0, y0, x0 + size, y0 + size, shape="disc" if round_ else "box")
    for _ in range(int(rng.integers(2, 5))):
        for _try in range(40):
            length, along_x = _u(rng, 2.0, 4.0), rng.random() < 0.5
            x0, y0 = _u(rng, 1.0, width - 1.0), _u(rng, 1.0, height - 1.0)
            legs = [(x0, y0, x0 + length, y0 + t) if along_x else (x0, y0, x0 + t, y0 + length)]
            if rng.random() < 0.35:
                leg = _u(rng, 1.0, 2.0)
                legs.append((x0, y0, x0 + t, y0 + leg) if along_x else (x0, y0, x0 + leg, y0 + t))
            around = [
                c.box(a - CLEAR_M, b - CLEAR_M, e + CLEAR_M, f + CLEAR_M) for a, b, e, f in legs
            ]
            blocked = any((c.box(*leg) & c.keep_out).any() for leg in legs)
            if not blocked and all(c.is_free(m) for m in around):
                for leg in legs:
                    c.furnish(c.box(*leg))
                break
    return c


def _curved(rng) -> _Canvas:
    """A round room inside a circular corridor, inside a square whose corners are rooms
    split by radial walls; doors through the curved walls, an arc partition or a round
    pillar in the round room, and some rounded corners."""
    t = _wall(rng)
    ring, w, band = _u(rng, 4.2, 5.6), _u(rng, 1.4, 1.8), _u(rng, 1.2, 1.9)
    side = round(2 * (ring + t + band), 2)
    c = _Canvas(side, side)
    c.carve(c.inside)
    cx = cy = side / 2
    inner = ring - w  # the corridor's inner edge; the round room is inside inner - t
    c.add(c.annulus(cx, cy, ring, ring + t))
    c.add(c.annulus(cx, cy, inner - t, inner))
    for sx, sy in ((0, 0), (1, 0), (1, 1), (0, 1)):
        if rng.random() < 0.5:
            r = _u(rng, 0.8, 1.8)
            ox, oy = (r, side - r)[sx], (r, side - r)[sy]
            corner = c.box(*((0, side - r)[sx], (0, side - r)[sy]), *((r, side)[sx], (r, side)[sy]))
            c.add(corner & ~c.disc(ox, oy, r))
    radial = [a for a in (0.0, 0.5, 1.0, 1.5) if rng.random() < 0.6]
    for a in radial:
        dx, dy = round(math.cos(a * math.pi)), round(math.sin(a * math.pi))
        reach = ring + t / 2
        if dx:
            x0, x1 = sorted((cx + dx * reach, side if dx > 0 else 0.0))
            c.add(c.box(x0, cy - t / 2, x1, cy + t / 2))
        else:
            y0, y1 = sorted((cy + dy * reach, side if dy > 0 else 0.0))
            c.add(c.box(cx - t / 2, y0, cx + t / 2, y1))
    # Door bearings: one per room of the band between radial walls, two if it is one room.
    angles = [a * math.pi for a in radial] or [rng.uniform(0, 2 * math.pi)]
    bearings = []
    for i, a0 in enumerate(angles):
        span = (angles[(i + 1) % len(angles)] - a0) % (2 * math.pi) or 2 * math.pi
        picks = (0.5,) if len(angles) > 1 else (0.25, 0.75)
        bearings += [a0 + span * (f + rng.uniform(-0.2, 0.2)) for f in picks]
    inner_bearings = list(rng.uniform(0, 2 * math.pi, size=int(rng.integers(1, 3))))
    if (
        len(inner_bearings) == 2
        and abs(math.remainder(inner_bearings[1] - inner_bearings[0], 2 * math.pi)) < 1.5
    ):
        inner_bearings[1] += math.pi
    for r0, r1, list_ in ((ring, ring + t, bearings), (inner - t, inner, inner_bearings)):
        for b in list_:
            dw = _u(rng, 0.95, 1.2)
            half = math.asin(dw / 2 / r0)
            c.carve(
                c.annulus(cx, cy, r0 - RES_M, r1 + RES_M) & c.sector(cx, cy, b - half, b + half)
            )
            rm = (r0 + r1) / 2
            centre = (round(cx + rm * math.cos(b), 3), round(cy + rm * math.sin(b), 3))
            c.doors.append(Door(*centre, dw, "arc"))
    room = inner - t
    pillar = _u(rng, 0.3, 0.5) if rng.random() < 0.5 else 0.0
    if pillar:
        c.furnish(c.disc(cx, cy, pillar))
    if room - 1.0 >= pillar + 1.2 and rng.random() < 0.7:
        r = _u(rng, pillar + 1.2, room - 1.0)
        a0, span = rng.uniform(0, 2 * math.pi), rng.uniform(0.5 * math.pi, 1.1 * math.pi)
        c.furnish(c.annulus(cx, cy, r, r + t) & c.sector(cx, cy, a0, a0 + span))
    return c


def _clutter(rng) -> _Canvas:
    """A grid of rooms joined by doors (a spanning tree and maybe a loop), furnished with
    shelves along walls, corner desks, tables and cabinets; some are stores with rows of
    shelving. Everything keeps CLEAR_M to everything else, or stands against a wall."""
    t = _wall(rng)
    nx, ny = (3, 2) if rng.random() < 0.6 else (2, 2)
    lo, hi = (4.0, 5.4) if nx == 3 else (5.0, 6.5)
    wx = [_u(rng, lo, hi) for _ in range(nx)]
    hy = [_u(rng, 4.0, 5.0) if nx == 3 else _u(rng, 4.5, 6.0) for _ in range(ny)]
    x0s = [round(sum(wx[:i]) + i * t, 2) for i in range(nx)]
    y0s = [round(sum(hy[:j]) + j * t, 2) for j in range(ny)]
    c = _Canvas(round(x0s[-1] + wx[-1], 2), round(y0s[-1] + hy[-1], 2))
    rooms = {
        (i, j): (x0s[i], y0s[j], x0s[i] + wx[i], y0s[j] + hy[j])
        for i in range(nx)
        for j in range(ny)
    }
    for box in rooms.values():
        c.carve(c.box(*box))
    pairs = [((i, j), (i + 1, j)) for i in range(nx - 1) for j in range(ny)]
    pairs += [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    for a, b in _spanning_edges(rng, list(rooms), pairs, extra=int(rng.random() < 0.6)):
        (ax0, ay0, ax1, ay1), (bx0, by0, _, _) = rooms[a], rooms[b]
        dw = _u(rng, 0.9, 1.2)
        if a[1] == b[1]:
            d0 = _u(rng, ay0 + 0.3, ay1 - 0.3 - dw)
            c.door(ax1, d0, bx0, d0 + dw, "y")
        else:
            d0 = _u(rng, ax0 + 0.3, ax1 - 0.3 - dw)
            c.door(d0, ay1, d0 + dw, by0, "x")
    for x0, y0, x1, y1 in rooms.values():
        if rng.random() < 0.3:
            _store(rng, c, x0, y0, x1, y1)
        else:
            _furnish_room(rng, c, x0, y0, x1, y1)
    return c


def _store(rng, c: _Canvas, x0, y0, x1, y1) -> None:
    """Rows of double-sided shelving along the room's longer side, aisles between."""
    along_x = (x1 - x0) >= (y1 - y0)
    across = (y1 - y0) if along_x else (x1 - x0)
    depth, aisle = _u(rng, 0.45, 0.6), _u(rng, 1.0, 1.3)
    end = _u(rng, 1.0, 1.4)
    rows = int((across - aisle) // (depth + aisle))
    start = (across - rows * depth - (rows - 1) * aisle) / 2
    for k in range(rows):
        a = round(start + k * (depth + aisle), 2)
        if along_x:
            box = (x0 + end, y0 + a, x1 - end, y0 + a + depth)
        else:
            box = (x0 + a, y0 + end, x0 + a + depth, y1 - end)
        c.place(*box)


def _furnish_room(rng, c: _Canvas, x0, y0, x1, y1) -> None:
    """Three to six pieces, drawn until they fit (or 30 tries): shelves and cabinets against a
    wall, flush with a corner or CLEAR_M from it; a desk in a corner; a table or a round bin
    standing free."""
    wanted, placed = int(rng.integers(3, 7)), 0
    for _ in range(30):
        if placed == wanted:
            break
        piece = rng.choice(["shelf", "desk", "table", "cabinet", "bin"])
        side = "wesn"[int(rng.integers(4))]
        if piece == "shelf":
            long, deep = _u(rng, 1.5, 3.0), _u(rng, 0.35, 0.5)
        elif piece == "desk":
            long, deep = _u(rng, 1.2, 1.8), _u(rng, 0.6, 0.8)
        elif piece == "cabinet":
            long, deep = _u(rng, 0.5, 1.0), _u(rng, 0.4, 0.6)
        else:
            long = deep = _u(rng, 0.8, 1.6) if piece == "table" else _u(rng, 0.35, 0.6)
        if piece in ("table", "bin"):
            px = _u(rng, x0 + CLEAR_M, x1 - CLEAR_M - long)
            py = _u(rng, y0 + CLEAR_M, y1 - CLEAR_M - deep)
            placed += c.place(
                px, py, px + long, py + deep, shape="disc" if piece == "bin" else "box"
            )
            continue
        flush = piece == "desk" or rng.random() < 0.5  # into a corner
        run0, run1 = (x0, x1) if side in "sn" else (y0, y1)
        if flush and rng.random() < 0.5:
            a, touch_end = run1 - long, "e" if side in "sn" else "n"
        elif flush:
            a, touch_end = run0, "w" if side in "sn" else "s"
        else:
            a, touch_end = _u(rng, run0 + CLEAR_M, max(run0 + CLEAR_M, run1 - CLEAR_M - long)), ""
        if side == "s":
            box = (a, y0, a + long, y0 + deep)
        elif side == "n":
            box = (a, y1 - deep, a + long, y1)
        elif side == "w":
            box = (x0, a, x0 + deep, a + long)
        else:
            box = (x1 - deep, a, x1, a + long)
        placed += c.place(*box, touching=side + touch_end)


DRAW: dict[str, Callable[[np.random.Generator], _Canvas]] = {
    "office": _office,
    "corridors": _corridors,
    "hall": _hall,
    "curved": _curved,
    "clutter": _clutter,
}
