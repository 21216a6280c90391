"""Grid geometry: the map frame (REP-103) and the cell/world conversions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Collapsed cell states, shared by planning, display and the map writers.
FREE = np.int8(0)
OCCUPIED = np.int8(1)
UNKNOWN = np.int8(-1)


@dataclass(frozen=True)
class GridGeometry:
    """A rows x cols grid of square cells in the map frame.

    Cell (row r, col c) covers [ox + c*res, ox + (c+1)*res) x [oy + r*res, oy + (r+1)*res):
    x right, y up, row 0 at the bottom (the ROS image's last row).
    """

    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    rows: int
    cols: int

    def __post_init__(self) -> None:
        if not self.resolution_m > 0:
            raise ValueError(f"grid resolution must be positive, got {self.resolution_m}")
        if self.rows <= 0 or self.cols <= 0:
            raise ValueError(f"grid shape must be positive, got {self.rows}x{self.cols}")

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    def cell_from_world(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cells containing the points; may lie outside the grid."""
        col = np.floor((np.asarray(x_m, dtype=float) - self.origin_x_m) / self.resolution_m)
        row = np.floor((np.asarray(y_m, dtype=float) - self.origin_y_m) / self.resolution_m)
        return row.astype(np.int64), col.astype(np.int64)

    def world_from_cell(self, row, col) -> tuple[np.ndarray, np.ndarray]:
        """Centres (x, y) in metres of the given cells."""
        x = self.origin_x_m + (np.asarray(col, dtype=float) + 0.5) * self.resolution_m
        y = self.origin_y_m + (np.asarray(row, dtype=float) + 0.5) * self.resolution_m
        return x, y

    def contains(self, row, col) -> np.ndarray:
        row = np.asarray(row)
        col = np.asarray(col)
        return (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)

    def cell_of_point(self, x_m: float, y_m: float) -> tuple[int, int]:
        """The (row, col) of one point, as plain ints."""
        row, col = self.cell_from_world(x_m, y_m)
        return int(row), int(col)
