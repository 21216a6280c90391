"""Amanatides-Woo traversal against a supersampled brute force and exact segment clipping."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from server.explore.raycast import max_cells_on_segment, segment_cells

SAMPLES_PER_CELL = 2000
SLACK = 1e-9

# Coordinates in grid units, with plenty of exact cell boundaries and half-cells.
coords = st.one_of(
    st.floats(-6.0, 6.0, allow_nan=False, allow_subnormal=False),
    st.integers(-6, 6).map(float),
    st.integers(-12, 12).map(lambda k: k / 2.0),
)
segments = st.tuples(coords, coords, coords, coords)


def brute_force_cells(x0, y0, x1, y1) -> list[tuple[int, int]]:
    """Cells of dense interior samples, in order of first appearance.

    Samples on a cell corner, to within SLACK, are dropped: a corner touches four cells, and
    which one a traversal lists there is a tie that floating point, not the floor
    convention, settles.
    """
    length = math.hypot(x1 - x0, y1 - y0)
    n = max(2, math.ceil(length * SAMPLES_PER_CELL))
    t = (np.arange(n) + 0.5) / n
    x = x0 + t * (x1 - x0)
    y = y0 + t * (y1 - y0)
    keep = ~((np.abs(x - np.round(x)) < SLACK) & (np.abs(y - np.round(y)) < SLACK))
    rows = _exact_floor(y, y0, y1, n)[keep]
    cols = _exact_floor(x, x0, x1, n)[keep]
    seen: dict[tuple[int, int], None] = {}
    change = np.ones(len(rows), dtype=bool)
    change[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
    for r, c in zip(rows[change].tolist(), cols[change].tolist(), strict=True):
        seen.setdefault((r, c), None)
    return list(seen)


def _exact_floor(v, a0, a1, n) -> np.ndarray:
    """floor of the samples v[k] = a0 + (k + 0.5) / n * (a1 - a0): from the floats, except
    within SLACK of an integer, where the sample's exact value decides (a float sample of a
    segment 1e-16 below a grid line can round onto it)."""
    out = np.floor(v).astype(np.int64)
    for k in np.flatnonzero(np.abs(v - np.round(v)) < SLACK).tolist():
        exact = Fraction(a0) + Fraction(2 * k + 1, 2 * n) * (Fraction(a1) - Fraction(a0))
        out[k] = math.floor(exact)
    return out


def clipped_length(x0, y0, x1, y1, row, col, slack=SLACK) -> float:
    """Length of the segment inside the (slightly grown) closed square of cell (row, col)."""
    t_lo, t_hi = 0.0, 1.0
    for p0, d, lo, hi in ((x0, x1 - x0, col, col + 1), (y0, y1 - y0, row, row + 1)):
        lo, hi = lo - slack, hi + slack
        if d == 0.0:
            if not lo <= p0 <= hi:
                return -1.0
            continue
        ta, tb = sorted(((lo - p0) / d, (hi - p0) / d))
        t_lo, t_hi = max(t_lo, ta), min(t_hi, tb)
    if t_hi < t_lo:
        return -1.0
    return (t_hi - t_lo) * math.hypot(x1 - x0, y1 - y0)


def is_subsequence(needle, haystack) -> bool:
    it = iter(haystack)
    return all(any(h == x for h in it) for x in needle)


@settings(deadline=None, max_examples=400)
@given(segments)
@example((0.5, 0.5, 3.0, 0.5))  # ends on a boundary, moving +x
@example((3.5, 0.5, 1.0, 0.5))  # ends on a boundary, moving -x
@example((0.5, 0.5, 0.5, -2.0))  # ends on a boundary, moving -y
@example((0.3, -2.302132862361297, -2.0, -4.834723644714709))  # rounding put t_max just < 1
@example((4.127555772777217, 1.066357757671799, -5.0, 2.294965609839984))
@example((0.5, 1.5, 1.5, 0.5))  # through a corner
@example((2.0, 2.0, 5.0, 5.0))  # corner to corner along the diagonal
@example((1.0, 3.0, 5.0, 3.0))  # along a grid line
@example((1.25, 1.25, 1.25, 1.25))  # a point
@example((-4.0, 0.0, 0.0, 5.999999999999999))  # passes 4e-16 from a corner
@example((0.0, 5.999999999999999, 3.0, 6.0))  # 1e-16 below a grid line until its end
def test_traversal_matches_the_supersampled_brute_force(seg):
    x0, y0, x1, y1 = seg
    cells = [tuple(rc) for rc in segment_cells(x0, y0, x1, y1).tolist()]
    assert cells[0] == (math.floor(y0), math.floor(x0))
    assert cells[-1] == (math.floor(y1), math.floor(x1))
    assert len(cells) == max_cells_on_segment(x0, y0, x1, y1)  # monotone and 4-connected
    assert len(set(cells)) == len(cells)
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        assert abs(r1 - r0) + abs(c1 - c0) == 1, "consecutive cells must be 4-neighbours"
    degenerate = x0 == x1 and y0 == y1
    for r, c in cells:
        length = clipped_length(x0, y0, x1, y1, r, c)
        assert length >= 0.0 if degenerate else length > 0.0, f"cell {(r, c)} misses the segment"
    assert is_subsequence(brute_force_cells(x0, y0, x1, y1), cells)


@pytest.mark.parametrize(
    ("seg", "expected"),
    [
        ((0.5, 0.5, 3.0, 0.5), [(0, 0), (0, 1), (0, 2), (0, 3)]),  # +x onto a boundary
        ((3.5, 0.5, 1.0, 0.5), [(0, 3), (0, 2), (0, 1)]),  # -x onto a boundary
        ((0.5, 0.5, 0.5, 2.0), [(0, 0), (1, 0), (2, 0)]),  # +y onto a boundary
        ((0.5, 2.5, 0.5, 1.0), [(2, 0), (1, 0)]),  # -y onto a boundary
        ((0.5, 0.5, -0.5, 0.5), [(0, 0), (0, -1)]),  # negative cells are fine unbounded
    ],
)
def test_hand_checked_traversals(seg, expected):
    assert [tuple(rc) for rc in segment_cells(*seg).tolist()] == expected


@settings(deadline=None, max_examples=300)
@given(segments, st.integers(1, 6), st.integers(1, 6))
def test_bounded_grid_keeps_exactly_the_in_grid_run(seg, rows, cols):
    everything = [tuple(rc) for rc in segment_cells(*seg).tolist()]
    bounded = [tuple(rc) for rc in segment_cells(*seg, rows=rows, cols=cols).tolist()]
    inside = [(r, c) for r, c in everything if 0 <= r < rows and 0 <= c < cols]
    assert bounded == inside
    if inside:  # a convex grid: the in-grid cells are one contiguous run of the traversal
        start = everything.index(inside[0])
        assert everything[start : start + len(inside)] == inside


def test_bounded_grid_entered_from_outside_and_left_again():
    cells = segment_cells(-2.5, 1.5, 7.5, 1.5, rows=3, cols=4).tolist()
    assert cells == [[1, 0], [1, 1], [1, 2], [1, 3]]
    assert segment_cells(-2.5, 5.5, 7.5, 5.5, rows=3, cols=4).shape == (0, 2)
