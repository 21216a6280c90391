"""Exact grid traversal of a segment (Amanatides & Woo, 1987), in grid units."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def max_cells_on_segment(gx0: float, gy0: float, gx1: float, gy1: float) -> int:
    """An upper bound on the number of cells a segment crosses (size of the output buffers)."""
    return int(abs(math.floor(gx1) - math.floor(gx0)) + abs(math.floor(gy1) - math.floor(gy0))) + 1


@njit(cache=True, nogil=True)
def axis_start(cell: int, g0: float, d: float):
    """Traversal set-up along one axis from coordinate g0 in `cell`, direction component d:
    (step, ray parameter t at the first cell boundary, t per cell). d = 0 never steps."""
    if d > 0:
        return 1, (cell + 1 - g0) / d, 1.0 / d
    if d < 0:
        return -1, (cell - g0) / d, -1.0 / d
    return 0, math.inf, math.inf


@njit(cache=True, nogil=True)
def traverse_segment(gx0, gy0, gx1, gy1, rows, cols, out_rows, out_cols) -> int:
    """Cells crossed by the segment (gx0, gy0) -> (gx1, gy1), near to far.

    Coordinates are in grid units (x = col, y = row, cell (r, c) covers [c, c+1) x [r, r+1)).
    Writes the in-grid cells into out_rows / out_cols (each at least max_cells_on_segment long;
    pass rows = cols = -1 for an unbounded grid) and returns how many were written. The last
    cell is the one holding the end point (floor convention), when it lies in the grid.
    """
    col = math.floor(gx0)
    row = math.floor(gy0)
    step_c, t_max_x, t_delta_x = axis_start(col, gx0, gx1 - gx0)
    step_r, t_max_y, t_delta_y = axis_start(row, gy0, gy1 - gy0)

    bounded = rows >= 0
    limit = out_rows.shape[0]
    # Step count from the end cell itself (floor convention), not from t reaching 1: an end
    # point on a boundary makes t_max land a rounding error either side of 1.
    end_col = math.floor(gx1)
    end_row = math.floor(gy1)
    steps = abs(end_col - col) + abs(end_row - row)
    n = 0
    entered = False
    for k in range(steps + 1):
        inside = not bounded or (0 <= row < rows and 0 <= col < cols)
        if inside:
            if n < limit:
                out_rows[n] = row
                out_cols[n] = col
                n += 1
            entered = True
        elif entered:
            break  # the grid is convex: once left, the segment never comes back
        if k == steps:
            break
        # An axis already at its end coordinate is never stepped again.
        if row == end_row or (col != end_col and t_max_x < t_max_y):
            col += step_c
            t_max_x += t_delta_x
        else:
            row += step_r
            t_max_y += t_delta_y
    return n


def segment_cells(gx0: float, gy0: float, gx1: float, gy1: float, rows: int = -1, cols: int = -1):
    """Convenience wrapper: the traversal as an (n, 2) int64 array of (row, col)."""
    size = max_cells_on_segment(gx0, gy0, gx1, gy1) + 2
    out_r = np.empty(size, dtype=np.int64)
    out_c = np.empty(size, dtype=np.int64)
    n = traverse_segment(gx0, gy0, gx1, gy1, rows, cols, out_r, out_c)
    return np.stack([out_r[:n], out_c[:n]], axis=1)
