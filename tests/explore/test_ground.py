"""The ground helpers: the box-filtered nearness test against the plain loop it replaces."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from server.explore.ground import near_any

coords = st.floats(-3, 3, allow_nan=False, width=64)


@settings(deadline=None, max_examples=300)
@given(
    st.integers(0, 30).flatmap(lambda n: arrays(np.float64, (n, 2), elements=coords)),
    st.integers(0, 6).flatmap(lambda k: arrays(np.float64, (k, 2), elements=coords)),
    st.sampled_from([0.0, 0.05, 0.5, 1.0, 1.5]),
)
def test_near_any_equals_the_loop_over_points(xy, points, radius):
    expected = np.zeros(len(xy), dtype=bool)
    for px, py in points:
        expected |= np.hypot(xy[:, 0] - px, xy[:, 1] - py) <= radius
    np.testing.assert_array_equal(near_any(xy[:, 0], xy[:, 1], points, radius), expected)


def test_near_any_on_a_grid_of_cell_centres_includes_the_rim():
    # Points exactly radius away (a 3-4-5 triangle) count as near, as np.hypot says.
    x = np.array([0.0, 3.0, 3.0, 3.0001])
    y = np.array([0.0, 4.0, 0.0, 4.0])
    np.testing.assert_array_equal(
        near_any(x, y, np.array([[0.0, 0.0]]), 5.0), [True, True, True, False]
    )
