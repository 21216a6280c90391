"""A straightforward numba reward surface, the yardstick for the fast one.

Per pose and beam: an exact traversal from the cell centre, the event masses, and an exp
per event pair whose means are within +-8 sigma; no templates, no early exit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from server.explore.raycast import traverse_segment


@njit(cache=True, nogil=True)
def _beam(prob, layer, gx, gy, angle, reach, res, sigma, z_min, z_max, out_r, out_c, p, w, mu):
    rows, cols = prob.shape[1], prob.shape[2]
    n = traverse_segment(
        gx, gy, gx + reach * math.cos(angle), gy + reach * math.sin(angle), -1, -1, out_r, out_c
    )
    survive = 1.0
    for i in range(n):
        rr, cc = out_r[i], out_c[i]
        o = prob[layer, rr, cc] if (0 <= rr < rows and 0 <= cc < cols) else 0.5
        p[i] = o * survive
        survive *= 1.0 - o
        d = res * math.hypot(cc + 0.5 - gx, rr + 0.5 - gy)
        mu[i] = 0.0 if d <= z_min else (z_max if d >= z_max else d)
        w[i] = o  # holds o until the weights are formed below
    p[n] = survive
    mu[n] = z_max
    tail = 1.0
    for i in range(n - 1, -1, -1):
        o = w[i]
        w[i] = p[i] * p[i] * tail
        tail *= o * o + (1.0 - o) * (1.0 - o)
    w[n] = p[n] * p[n]
    q_all = tail
    norm = 1.0 / math.sqrt(4.0 * math.pi * sigma * sigma)
    window = 8.0 * sigma
    sum_w = 0.0
    s_pp = 0.0
    s_pw = 0.0
    for l in range(n + 1):
        sum_w += w[l]
        for j in range(n + 1):
            dmu = mu[l] - mu[j]
            if abs(dmu) <= window:
                k = norm * math.exp(-dmu * dmu / (4.0 * sigma * sigma))
                s_pp += p[j] * p[l] * k
                s_pw += p[j] * w[l] * k
    return math.log(norm * sum_w) + math.log(q_all * s_pp) - 2.0 * math.log(s_pw)


@njit(parallel=True, cache=True, nogil=True)
def reference_surface(prob, pose_rows, pose_cols, angles, layers, res, sigma, z_min, z_max):
    """float64 (n,): panorama rewards at cell centres, the straightforward way."""
    reach = z_max / res
    size = int(2 * reach) + 8
    out = np.empty(pose_rows.shape[0])
    for i in prange(pose_rows.shape[0]):
        out_r = np.empty(size, dtype=np.int64)
        out_c = np.empty(size, dtype=np.int64)
        p = np.empty(size + 1)
        w = np.empty(size + 1)
        mu = np.empty(size + 1)
        gx = pose_cols[i] + 0.5
        gy = pose_rows[i] + 0.5
        total = 0.0
        for b in range(angles.shape[0]):
            total += _beam(
                prob,
                layers[b],
                gx,
                gy,
                angles[b],
                reach,
                res,
                sigma,
                z_min,
                z_max,
                out_r,
                out_c,
                p,
                w,
                mu,
            )
        out[i] = total
    return out
