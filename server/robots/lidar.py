"""Exact 2D range readings on a ground-truth grid (a simulated planning laser)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from server.explore.geometry import GridGeometry
from server.explore.raycast import axis_start


@njit(cache=True, nogil=True)
def _first_hit(solid, gx, gy, angle, max_cells):
    """Distance (cells) along the ray to the first solid cell's boundary; inf if none."""
    rows, cols = solid.shape
    dx = math.cos(angle)
    dy = math.sin(angle)
    col = math.floor(gx)
    row = math.floor(gy)
    if not (0 <= row < rows and 0 <= col < cols) or solid[row, col]:
        return 0.0
    step_c, t_max_x, t_dx = axis_start(col, gx, dx)
    step_r, t_max_y, t_dy = axis_start(row, gy, dy)
    while True:
        if t_max_x < t_max_y:
            t = t_max_x
            col += step_c
            t_max_x += t_dx
        else:
            t = t_max_y
            row += step_r
            t_max_y += t_dy
        if t >= max_cells:  # a return at z_max or beyond is no return, as insertion reads it
            return math.inf
        if not (0 <= row < rows and 0 <= col < cols) or solid[row, col]:
            return t


@njit(parallel=True, cache=True, nogil=True)
def _scan(solid, gx, gy, angles, max_cells, out):
    for k in prange(angles.shape[0]):
        out[k] = _first_hit(solid, gx, gy, angles[k], max_cells)


def ground_truth_scan(
    solid: np.ndarray, geometry: GridGeometry, x_m: float, y_m: float, angles_rad, z_max_m: float
) -> np.ndarray:
    """Ranges (m) from (x_m, y_m) to the first solid cell along each angle.

    solid: bool (rows, cols); outside the grid counts as solid. A range beyond z_max_m
    is +inf (no return), so insertion treats the beam as free out to z_max.
    """
    angles = np.ascontiguousarray(angles_rad, dtype=np.float64)
    out = np.empty(angles.shape[0])
    g = geometry
    _scan(
        np.ascontiguousarray(solid, dtype=np.bool_),
        (x_m - g.origin_x_m) / g.resolution_m,
        (y_m - g.origin_y_m) / g.resolution_m,
        angles,
        z_max_m / g.resolution_m,
        out,
    )
    ranges = out * g.resolution_m
    ranges[ranges > z_max_m] = np.inf
    return ranges
