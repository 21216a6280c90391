"""The reward kernels' pieces against slow, obvious loops over the same arrays."""

from __future__ import annotations

import json
import os
import subprocess
import sys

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


COMPILE_ONE_PASS = """
import sys

import numpy as np
from server.explore import reward_kernels as rk

width = int(sys.argv[1])
z = np.zeros(64)
getattr(rk, f"_BAND_{width}")(z, z, np.zeros(width * 16), 16, 0, 8, 0)
"""

LOAD_AND_CHECK = """
import json

import numpy as np
from server.explore import reward_kernels as rk

z = np.zeros(64)
names = {}
for width in (8, 4):
    kernel = getattr(rk, f"_BAND_{width}")
    kernel(z, z, np.zeros(width * 16), 16, 0, 8, 0)
    names[width] = [c.fndesc.mangled_name for c in kernel.overloads.values()]
rng = np.random.default_rng(12)
n_elem, n, near, width = 40, 30, 2, 12
band = rng.random(width * n_elem)
p = np.zeros(n + width + 8)
r = np.zeros(n + width + 8)
p[n + width :] = np.nan
r[n + width :] = np.nan
p[:n], r[:n] = rng.random(n), rng.random(n)
got = rk.band_sums(p, r, band, n_elem, near, n, width)
print(json.dumps({"names": names, "got": list(got), "p": list(p[:n]), "r": list(r[:n]),
                  "band": list(band)}))
"""


def test_band_passes_compiled_in_two_processes_keep_their_own_symbols(tmp_path):
    """Two processes each compile one width first into an empty cache, so each takes the
    first number of its process's counter; a third loads both and calls band_sums on a
    width that needs both (12 = 8 + 4). Named by width, their symbols differ, and the sums
    equal the pairs one by one (with one shared symbol, width 4 ran width 8's code)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    for width in ("8", "4"):
        subprocess.run(
            [sys.executable, "-c", COMPILE_ONE_PASS, width], env=env, check=True, timeout=300
        )
    done = subprocess.run(
        [sys.executable, "-c", LOAD_AND_CHECK], env=env, capture_output=True, text=True,
        check=True, timeout=300,
    )  # fmt: skip
    out = json.loads(done.stdout)
    (eight,), (four,) = out["names"]["8"], out["names"]["4"]
    assert eight != four
    n = len(out["p"])
    p = np.zeros(n + 12 + 8)
    r = np.zeros(n + 12 + 8)
    p[:n], r[:n] = out["p"], out["r"]
    expected = band_pairs(p, r, np.array(out["band"]), 40, 2, n, 12)
    np.testing.assert_allclose(out["got"], expected, rtol=1e-12)
