"""GridGeometry: cell/world round trips, the floor convention and REP-103 orientation."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from server.explore.geometry import GridGeometry

origins = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)
resolutions = st.floats(0.01, 2.0)
cell_indices = st.integers(-500, 500)


@settings(deadline=None, max_examples=300)
@given(origins, origins, resolutions, cell_indices, cell_indices)
def test_world_from_cell_then_cell_from_world_is_the_same_cell(ox, oy, res, row, col):
    g = GridGeometry(ox, oy, res, rows=10, cols=10)  # cells outside the grid convert too
    x, y = g.world_from_cell(row, col)
    assert g.cell_of_point(float(x), float(y)) == (row, col)


@settings(deadline=None, max_examples=300)
@given(origins, origins, resolutions, st.floats(-200, 200), st.floats(-200, 200))
def test_a_point_maps_to_the_cell_whose_square_contains_it(ox, oy, res, x, y):
    g = GridGeometry(ox, oy, res, rows=10, cols=10)
    row, col = g.cell_of_point(x, y)
    slack = 1e-9 * res  # floating point decides points within rounding of an edge
    assert ox + col * res - slack <= x < ox + (col + 1) * res + slack
    assert oy + row * res - slack <= y < oy + (row + 1) * res + slack


@settings(deadline=None, max_examples=300)
@given(
    st.integers(-64, 64),
    st.integers(-64, 64),
    st.integers(-4, 2),
    st.integers(-(2**20), 2**20),
    st.integers(-(2**20), 2**20),
)
def test_dyadic_grids_follow_the_half_open_squares_exactly(ox_q, oy_q, res_exp, xq, yq):
    # With power-of-two resolutions and 1/1024 m coordinates every quantity is exact,
    # so points on a cell edge must go to the cell above / right of it (floor).
    res = 2.0**res_exp
    ox, oy, x, y = ox_q / 16, oy_q / 16, xq / 1024, yq / 1024
    g = GridGeometry(ox, oy, res, rows=3, cols=3)
    row, col = g.cell_of_point(x, y)
    fr = Fraction(res)
    assert Fraction(ox) + col * fr <= Fraction(x) < Fraction(ox) + (col + 1) * fr
    assert Fraction(oy) + row * fr <= Fraction(y) < Fraction(oy) + (row + 1) * fr


def test_rep103_rows_grow_with_y_and_cols_with_x():
    g = GridGeometry(-1.0, 2.0, 0.5, rows=4, cols=6)
    assert g.cell_of_point(-1.0, 2.0) == (0, 0)  # the origin is cell (0, 0)'s lower-left
    assert g.cell_of_point(-0.9, 2.1) == (0, 0)
    assert g.cell_of_point(-0.9, 2.6) == (1, 0)  # up: the row grows
    assert g.cell_of_point(-0.4, 2.1) == (0, 1)  # right: the column grows
    assert g.cell_of_point(-1.01, 1.99) == (-1, -1)  # below-left of the grid
    x, y = g.world_from_cell(3, 5)
    assert (float(x), float(y)) == (1.75, 3.75)  # centres


def test_vectorized_conversions_and_contains():
    g = GridGeometry(0.0, 0.0, 0.05, rows=20, cols=30)
    rows = np.array([-1, 0, 19, 20, 5])
    cols = np.array([0, -1, 29, 3, 30])
    x, y = g.world_from_cell(rows, cols)
    back_r, back_c = g.cell_from_world(x, y)
    np.testing.assert_array_equal(back_r, rows)
    np.testing.assert_array_equal(back_c, cols)
    assert back_r.dtype == np.int64
    np.testing.assert_array_equal(g.contains(rows, cols), [False, False, True, False, False])
    assert g.shape == (20, 30)


@pytest.mark.parametrize(("res", "rows", "cols"), [(0.0, 1, 1), (-0.1, 1, 1), (0.1, 0, 3)])
def test_invalid_geometries_are_rejected(res, rows, cols):
    with pytest.raises(ValueError):
        GridGeometry(0.0, 0.0, res, rows, cols)
