"""The reward kernels' pieces against slow, obvious loops over the same arrays."""

from __future__ import annotations

import numpy as np
import pytest

from server.explore.beams import beam_templates
from server.explore.geometry import GridGeometry
from server.explore.reward import RewardSurface, reward_at_cells
from server.explore.reward_kernels import POSE_BLOCK, WORKERS, band_sums


def band_pairs(p, r, band, n_elem, near, n, width):
    """Every pair (l, j = l + 1 + m) of the band with near <= l < j < n, one at a time."""
    s2 = c2 = 0.0
    for m in range(width):
        for l in range(near, n):
            j = l + 1 + m
            if j < n:
                k = band[m * n_elem + l]
                s2 += k * p[l] * p[j]
                c2 += k * (r[l] * p[j] + p[l] * r[j])
    return s2, c2


@pytest.mark.parametrize("width", [1, 2, 3, 5, 7, 8, 9, 11, 12, 15, 16, 17, 19])
def test_band_sums_equal_the_pairs_one_by_one(width):
    """Every width is some passes of 8, 4, 2 and 1 diagonals; nothing past n + width is read
    (NaN there would show), and the zeros from n on stand for the pairs past the last event."""
    rng = np.random.default_rng(width)
    for _ in range(20):
        n_elem = int(rng.integers(1, 140))
        n = int(rng.integers(0, n_elem + 1))
        near = int(rng.integers(0, n + 1))
        band = rng.random(width * n_elem)
        p = np.full(n + width + 8, np.nan)
        r = np.full(n + width + 8, np.nan)
        p[:n], r[:n] = rng.random(n), rng.random(n)
        p[n : n + width], r[n : n + width] = 0.0, 0.0
        expected = band_pairs(p, r, band, n_elem, near, n, width)
        got = band_sums(p, r, band, n_elem, near, n, width)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-300)


def test_the_work_queue_computes_every_block_once():
    """More blocks than workers: the surface over all poses equals it block by block (a
    block computed by a single ticket), and the cached beam table sums to the same."""
    rng = np.random.default_rng(7)
    prob = rng.uniform(0.02, 0.98, size=(4, 40, 50)).astype(np.float32)
    templates = beam_templates(12, 0.05)
    n_poses = (WORKERS + 6) * POSE_BLOCK + 5
    cells = np.stack([rng.integers(0, 40, n_poses), rng.integers(0, 50, n_poses)], axis=1)
    rewards, bounds = reward_at_cells(prob, cells, templates)
    for first in range(0, n_poses, POSE_BLOCK):
        block = cells[first : first + POSE_BLOCK]
        expected, expected_bounds = reward_at_cells(prob, block, templates)
        np.testing.assert_array_equal(rewards[first : first + POSE_BLOCK], expected)
        np.testing.assert_array_equal(bounds[first : first + POSE_BLOCK], expected_bounds)
    surface = RewardSurface(GridGeometry(0.0, 0.0, 0.05, 40, 50), templates)
    np.testing.assert_array_equal(surface.evaluate(prob, cells), rewards)
