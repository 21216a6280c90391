"""Exact Euclidean distance transform of a boolean grid (Felzenszwalb-Huttenlocher)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, nogil=True)
def _lower_envelope_1d(f, out, v, hv, z):
    """Exact 1-D squared-distance transform: out[q] = min_p (q - p)^2 + f[p].

    f, out: (n,) float64, +inf where a sample is absent. Scratch: v (n,) int64
    parabola apexes, hv (n,) float64 their f[p] + p^2, z (n + 1,) float64 the
    envelope's breakpoints. Absent samples never enter the envelope, so no
    inf - inf arithmetic happens; out is +inf everywhere if all are absent.
    """
    n = f.shape[0]
    k = -1
    for q in range(n):
        fq = f[q]
        if fq == np.inf:
            continue
        hq = fq + q * q
        if k < 0:
            k = 0
            v[0] = q
            hv[0] = hq
            z[0] = -np.inf
            z[1] = np.inf
            continue
        # Drop parabolas hidden by the new one; z[0] = -inf stops the loop at k = 0.
        s = 0.0
        while True:
            s = (hq - hv[k]) / (2.0 * (q - v[k]))
            if s <= z[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        hv[k] = hq
        z[k] = s
        z[k + 1] = np.inf
    if k < 0:
        for q in range(n):
            out[q] = np.inf
        return
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        p = v[k]
        out[q] = (q - p) * (q - p) + f[p]


@njit(cache=True, nogil=True)
def _column_distances(mask):
    """Distance in cells down each column to the nearest True cell, +inf if none.

    This is the first Felzenszwalb-Huttenlocher pass for a 0/inf input, done as
    two row-major sweeps (cache friendly) instead of a strided envelope per column.
    """
    rows, cols = mask.shape
    out = np.empty((rows, cols), dtype=np.float64)
    for c in range(cols):
        out[0, c] = 0.0 if mask[0, c] else np.inf
    for r in range(1, rows):
        for c in range(cols):
            out[r, c] = 0.0 if mask[r, c] else out[r - 1, c] + 1.0
    for r in range(rows - 2, -1, -1):
        for c in range(cols):
            below = out[r + 1, c] + 1.0
            if below < out[r, c]:
                out[r, c] = below
    return out


@njit(cache=True, parallel=True, nogil=True)
def _squared_edt(mask):
    rows, cols = mask.shape
    along_cols = _column_distances(mask)
    out = np.empty((rows, cols), dtype=np.float64)
    for r in prange(rows):
        f = along_cols[r] * along_cols[r]
        v = np.empty(cols, dtype=np.int64)
        hv = np.empty(cols, dtype=np.float64)
        z = np.empty(cols + 1, dtype=np.float64)
        _lower_envelope_1d(f, out[r], v, hv, z)
    return out


def squared_distance_to_mask(mask: np.ndarray) -> np.ndarray:
    """Squared Euclidean distance, in cells^2, from each cell centre to the nearest True cell.

    mask: (rows, cols) bool. Returns (rows, cols) float64, exact (integer-valued);
    0 on True cells, +inf everywhere when mask has no True cell.
    """
    mask = np.ascontiguousarray(mask, dtype=np.bool_)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {mask.shape}")
    if mask.size == 0:
        return np.zeros(mask.shape, dtype=np.float64)
    return _squared_edt(mask)


def distance_to_mask_cells(mask: np.ndarray) -> np.ndarray:
    """Euclidean distance, in cells, from each cell centre to the nearest True cell centre.

    mask: (rows, cols) bool. Returns (rows, cols) float64; 0 on True cells,
    +inf everywhere when mask has no True cell.
    """
    return np.sqrt(squared_distance_to_mask(mask))
