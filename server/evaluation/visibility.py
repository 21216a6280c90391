"""Line of sight on a ground-truth grid, and the area a set of captures covers."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from server.explore.geometry import GridGeometry
from server.explore.planning import path_costs
from server.explore.raycast import axis_start


@njit(cache=True, nogil=True)
def line_is_clear(solid, gx0, gy0, gx1, gy1) -> bool:
    """Whether the segment (grid units) crosses no solid cell, end cells included."""
    rows, cols = solid.shape
    col = math.floor(gx0)
    row = math.floor(gy0)
    end_c = math.floor(gx1)
    end_r = math.floor(gy1)
    step_c, t_max_x, t_dx = axis_start(col, gx0, gx1 - gx0)
    step_r, t_max_y, t_dy = axis_start(row, gy0, gy1 - gy0)
    for _ in range(abs(end_c - col) + abs(end_r - row) + 1):
        if not (0 <= row < rows and 0 <= col < cols) or solid[row, col]:
            return False
        if row == end_r and col == end_c:
            return True
        if t_max_x < t_max_y:
            col += step_c
            t_max_x += t_dx
        else:
            row += step_r
            t_max_y += t_dy
    return True


@njit(parallel=True, cache=True, nogil=True)
def _covered(solid, targets_r, targets_c, capture_gx, capture_gy, reach_cells, out):
    for i in prange(targets_r.shape[0]):
        tx = targets_c[i] + 0.5
        ty = targets_r[i] + 0.5
        for k in range(capture_gx.shape[0]):
            if math.hypot(tx - capture_gx[k], ty - capture_gy[k]) > reach_cells:
                continue
            if line_is_clear(solid, capture_gx[k], capture_gy[k], tx, ty):
                out[i] = True
                break


def reachable_free(solid: np.ndarray, geometry: GridGeometry, start_xy) -> np.ndarray:
    """bool (rows, cols): free cells connected (8-way) to the start's cell."""
    row, col = geometry.cell_of_point(*start_xy)
    if not geometry.contains(row, col) or solid[row, col]:
        return np.zeros(geometry.shape, dtype=bool)
    return np.isfinite(path_costs(~solid, (row, col), geometry.resolution_m))


def reachable_from_any(solid: np.ndarray, geometry: GridGeometry, points_xy) -> np.ndarray:
    """bool (rows, cols): free cells connected (8-way) to any of the points (a team's starts,
    or its captures); a point in a component already found adds nothing and costs nothing."""
    reachable = np.zeros(geometry.shape, dtype=bool)
    for x, y in np.asarray(points_xy, dtype=float).reshape(-1, 2):
        row, col = geometry.cell_of_point(x, y)
        if geometry.contains(row, col) and not reachable[row, col] and not solid[row, col]:
            reachable |= reachable_free(solid, geometry, (x, y))
    return reachable


def covered_cells(
    solid, geometry: GridGeometry, captures_xy, reach_m: float, targets
) -> np.ndarray:
    """bool (rows, cols): target cells whose centre some capture sees within reach_m."""
    out = np.zeros(geometry.shape, dtype=bool)
    cells = np.argwhere(targets)
    xy = np.asarray(captures_xy, dtype=float).reshape(-1, 2)
    if len(cells) == 0 or len(xy) == 0:
        return out
    hit = np.zeros(len(cells), dtype=bool)
    g = geometry
    _covered(
        np.ascontiguousarray(solid, dtype=np.bool_),
        cells[:, 0].copy(),
        cells[:, 1].copy(),
        (xy[:, 0] - g.origin_x_m) / g.resolution_m,
        (xy[:, 1] - g.origin_y_m) / g.resolution_m,
        reach_m / g.resolution_m,
        hit,
    )
    out[cells[hit, 0], cells[hit, 1]] = True
    return out
