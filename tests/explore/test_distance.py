"""The exact distance transform against a brute-force minimum over all mask cells."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from server.explore.distance import distance_to_mask_cells, squared_distance_to_mask


def brute_squared_distance(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.indices(mask.shape)
    targets = np.argwhere(mask)
    if len(targets) == 0:
        return np.full(mask.shape, np.inf)
    d_sq = (rows[..., None] - targets[:, 0]) ** 2 + (cols[..., None] - targets[:, 1]) ** 2
    return d_sq.min(axis=-1).astype(np.float64)


masks = st.tuples(st.integers(1, 12), st.integers(1, 12)).flatmap(
    lambda shape: arrays(np.bool_, shape)
)


@settings(deadline=None, max_examples=300)
@given(masks)
def test_squared_distance_equals_brute_force(mask):
    assert np.array_equal(squared_distance_to_mask(mask), brute_squared_distance(mask))


@settings(deadline=None, max_examples=50)
@given(st.integers(0, 2**32 - 1), st.floats(0.001, 0.2))
def test_sparse_larger_grids_equal_brute_force(seed, density):
    # Sparse points make long envelopes with many breakpoints, unlike dense masks.
    mask = np.random.default_rng(seed).random((37, 23)) < density
    assert np.array_equal(squared_distance_to_mask(mask), brute_squared_distance(mask))


def test_distance_is_the_square_root():
    mask = np.zeros((5, 6), dtype=bool)
    mask[1, 4] = True
    expected = np.sqrt(brute_squared_distance(mask))
    np.testing.assert_array_equal(distance_to_mask_cells(mask), expected)
    assert distance_to_mask_cells(mask)[4, 0] == 5.0  # a 3-4-5 triangle


def test_all_false_is_inf_everywhere():
    d = distance_to_mask_cells(np.zeros((4, 7), dtype=bool))
    assert d.shape == (4, 7) and d.dtype == np.float64
    assert np.all(np.isposinf(d))


def test_all_true_is_zero_everywhere():
    assert np.array_equal(distance_to_mask_cells(np.ones((3, 5), dtype=bool)), np.zeros((3, 5)))


def test_single_row_and_single_column():
    row = np.array([[False, True, False, False, True, False, False]])
    expected = np.array([[1, 0, 1, 1, 0, 1, 2]], dtype=float)
    np.testing.assert_array_equal(distance_to_mask_cells(row), expected)
    np.testing.assert_array_equal(distance_to_mask_cells(row.T), expected.T)


def test_accepts_non_contiguous_and_non_bool_input():
    mask = np.zeros((8, 9), dtype=np.int8)
    mask[2, 3] = 1
    view = mask[::2, ::-1]
    expected = brute_squared_distance(view.astype(bool))
    assert np.array_equal(squared_distance_to_mask(view), expected)


def test_empty_grid():
    assert squared_distance_to_mask(np.zeros((0, 4), dtype=bool)).shape == (0, 4)
