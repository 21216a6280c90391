"""Drawing floor plans on a 0.05 m grid: the canvas (carve spaces, add walls, doors and
furniture with clearance) and the random lengths and graphs the plan kinds draw from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from server.explore.geometry import GridGeometry

RES_M = 0.05
MARGIN_CELLS = 5  # the outer wall and a rim of unknown around the footprint
CLEAR_M = 0.9  # the least gap beside furniture, pillars and partitions: a robot passes


@dataclass(frozen=True)
class Door:
    """An opening in a wall: its centre (metres, map frame), width, and the axis the opening
    runs along ("x": a gap in a wall running along x; "y"; or "arc" in a curved wall)."""

    x_m: float
    y_m: float
    width_m: float
    along: str


def uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A length drawn in [lo, hi], on the 0.05 m grid so walls keep exact thicknesses."""
    return round(round(rng.uniform(lo, hi) / RES_M) * RES_M, 2)


def wall_thickness(rng: np.random.Generator) -> float:
    return float(rng.choice([0.1, 0.15, 0.2]))


class Canvas:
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


def split_span(
    rng, x0: float, x1: float, lo: float, hi: float, t: float
) -> list[tuple[float, float]]:
    """[x0, x1) cut into spans of lo..hi m with walls of t between them."""
    spans, x = [], x0
    while x1 - x > hi:
        w = uniform(rng, lo, hi)
        if x1 - (x + w + t) < lo:
            w = round(round((x1 - x - t) / 2 / RES_M) * RES_M, 2)
        spans.append((x, x + w))
        x = round(x + w + t, 2)
    spans.append((x, x1))
    return spans


def spanning_edges(rng, nodes: list, edges: list, extra: int) -> list:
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
