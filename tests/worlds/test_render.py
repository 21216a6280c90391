"""The ray caster against a brute-force oracle: the nearest solid cell by slab tests."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from server.explore.geometry import GridGeometry
from server.worlds.render import render_views
from server.worlds.world import make_world

RES = 0.1


def oracle_t(solid: np.ndarray, geometry: GridGeometry, x, y, dx, dy) -> float:
    """Distance (per unit of (dx, dy)) to the first solid cell or the grid's edge, by
    intersecting the ray with every solid cell's box (slab method). A direction component
    as small as 1e-313 (hypothesis finds them) puts a slab at an overflowing, infinite t."""
    with np.errstate(over="ignore"):
        return _oracle_t(solid, geometry, x, y, dx, dy)


def _oracle_t(solid: np.ndarray, geometry: GridGeometry, x, y, dx, dy) -> float:
    x0, y0 = geometry.origin_x_m, geometry.origin_y_m
    rows, cols = solid.shape
    best = math.inf
    for r, c in zip(*np.nonzero(solid), strict=True):
        lo = []
        hi = []
        for p, d, a, b in (
            (x, dx, x0 + c * RES, x0 + (c + 1) * RES),
            (y, dy, y0 + r * RES, y0 + (r + 1) * RES),
        ):
            if d == 0:
                if not a <= p < b:
                    break
                lo.append(-math.inf)
                hi.append(math.inf)
            else:
                t1, t2 = (a - p) / d, (b - p) / d
                lo.append(min(t1, t2))
                hi.append(max(t1, t2))
        else:
            t_in, t_out = max(lo), min(hi)
            if t_out > t_in >= 0:
                best = min(best, t_in)
    # Leaving the grid counts as a wall.
    exits = []
    for p, d, a, b in ((x, dx, x0, x0 + cols * RES), (y, dy, y0, y0 + rows * RES)):
        if d > 0:
            exits.append((b - p) / d)
        elif d < 0:
            exits.append((a - p) / d)
    return min(best, *exits)


@settings(max_examples=60, deadline=None)
@given(
    cells=st.lists(st.booleans(), min_size=144, max_size=144),
    seed=st.integers(0, 2**31 - 1),
    angle=st.floats(-math.pi, math.pi, allow_nan=False),
)
@example(cells=[False] * 144, seed=0, angle=2.2250738585e-313)  # sin(angle) is subnormal
def test_horizon_depth_is_the_distance_to_the_first_solid_cell(cells, seed, angle):
    solid = np.array(cells, dtype=bool).reshape(12, 12)
    free = np.argwhere(~solid)
    if len(free) == 0:
        return
    rng = np.random.default_rng(seed)
    r, c = free[rng.integers(len(free))]
    geometry = GridGeometry(-0.37, 0.21, RES, 12, 12)
    x = geometry.origin_x_m + (c + rng.uniform(0.05, 0.95)) * RES
    y = geometry.origin_y_m + (r + rng.uniform(0.05, 0.95)) * RES
    world = make_world("random", geometry, solid, [(x, y)], posters=())
    dx, dy = math.cos(angle), math.sin(angle)
    _, t = render_views(world, x, y, 0.5, [[dx]], [[dy]], [0.0])
    expected = oracle_t(solid, geometry, x, y, dx, dy)
    assert math.isclose(float(t[0, 0, 0]), expected, rel_tol=1e-5, abs_tol=1e-6)


def test_a_viewpoint_inside_a_wall_renders_nothing():
    geometry = GridGeometry(0.0, 0.0, RES, 4, 4)
    solid = np.zeros((4, 4), dtype=bool)
    solid[1, 1] = True
    world = make_world("speck", geometry, solid, [(0.05, 0.05)], posters=())
    color, t = render_views(world, 0.15, 0.15, 0.5, [[1.0, 0.0]], [[0.0, 1.0]], [0.0, 0.3])
    assert not t.any() and not color.any()
