"""Yamauchi frontiers: free cells next to unknown ones, grouped and ranked by path cost."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from server.explore.geometry import FREE, UNKNOWN
from server.explore.planning import nearest_reachable_each

# Groups smaller than this (cells) are dropped as noise: at 0.05 m, 5 cells is
# a 0.25 m gap, narrower than the robot, and single unknown specks between scan
# rays would otherwise each become a goal.
DEFAULT_MIN_GROUP_CELLS = 5
# How far (cells) a group's centroid may be moved to reach a traversable cell:
# 2 m at 0.05 m. Frontier cells border unknown space, so they lie inside the
# inflated zone themselves, and a curved frontier's centroid may sit in unknown.
DEFAULT_SNAP_RADIUS_CELLS = 40.0


@dataclass(frozen=True, eq=False)
class FrontierGroup:
    """One 8-connected group of frontier cells."""

    cells: np.ndarray
    """(n, 2) int64 (row, col) of the group's cells, row-major order, read-only."""
    centroid_rc: tuple[float, float]
    """(mean row, mean col) of the cells, in cell units; may fall on a non-free cell."""

    @property
    def size(self) -> int:
        return int(self.cells.shape[0])


class FrontierGoal(NamedTuple):
    """A reachable goal for one frontier group; unpacks as (group_index, goal_cell, cost_m)."""

    group_index: int
    """Index into the groups list the goal was chosen from."""
    goal_cell: tuple[int, int]
    """(row, col) of the traversable, reachable cell nearest the group's centroid."""
    cost_m: float
    """Path length from the robot to goal_cell, metres."""


def frontier_cells(collapsed: np.ndarray) -> np.ndarray:
    """FREE cells with at least one 4-connected UNKNOWN neighbour.

    collapsed: (rows, cols) int8 of FREE / OCCUPIED / UNKNOWN. Cells outside the
    grid are not unknown, so the grid's edge alone makes no frontier.
    Returns (rows, cols) bool.
    """
    collapsed = np.asarray(collapsed)
    if collapsed.ndim != 2:
        raise ValueError(f"collapsed grid must be 2-D, got shape {collapsed.shape}")
    return _frontier_mask(np.ascontiguousarray(collapsed, dtype=np.int8), FREE, UNKNOWN)


@njit(cache=True, nogil=True)
def _frontier_mask(collapsed, free, unknown):
    rows, cols = collapsed.shape
    out = np.zeros((rows, cols), dtype=np.bool_)
    for r in range(rows):
        for c in range(cols):
            if collapsed[r, c] != free:
                continue
            out[r, c] = (
                (r > 0 and collapsed[r - 1, c] == unknown)
                or (r + 1 < rows and collapsed[r + 1, c] == unknown)
                or (c > 0 and collapsed[r, c - 1] == unknown)
                or (c + 1 < cols and collapsed[r, c + 1] == unknown)
            )
    return out


@njit(cache=True, nogil=True)
def _grouped_8_connected(mask):
    """The 8-connected components of mask, numbered in row-major order of their first cell.

    mask: (rows, cols) bool. Returns (cells, sizes, centroids): cells (n, 2) int64 of
    (row, col), the components one after another in label order, each in row-major order;
    sizes (count,) int64; centroids (count, 2) float64, the mean (row, col). A flood fill
    labels them, then a counting sort by label groups them, so no full-grid index arrays
    are built.
    """
    rows, cols = mask.shape
    n = 0
    for r in range(rows):
        for c in range(cols):
            if mask[r, c]:
                n += 1
    labels = np.full((rows, cols), -1, dtype=np.int32)
    queue = np.empty((n, 2), dtype=np.int32)
    sizes = np.zeros(n, dtype=np.int64)
    count = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if not mask[r0, c0] or labels[r0, c0] >= 0:
                continue
            labels[r0, c0] = count
            queue[0, 0] = r0
            queue[0, 1] = c0
            head = 0
            tail = 1
            while head < tail:
                r = queue[head, 0]
                c = queue[head, 1]
                head += 1
                for nr in range(max(r - 1, 0), min(r + 2, rows)):
                    for nc in range(max(c - 1, 0), min(c + 2, cols)):
                        if mask[nr, nc] and labels[nr, nc] < 0:
                            labels[nr, nc] = count
                            queue[tail, 0] = nr
                            queue[tail, 1] = nc
                            tail += 1
            sizes[count] = tail
            count += 1
    sizes = sizes[:count]
    slot = np.zeros(count, dtype=np.int64)
    for k in range(1, count):
        slot[k] = slot[k - 1] + sizes[k - 1]
    cells = np.empty((n, 2), dtype=np.int64)
    sums = np.zeros((count, 2), dtype=np.int64)
    for r in range(rows):
        for c in range(cols):
            k = labels[r, c]
            if k >= 0:
                cells[slot[k], 0] = r
                cells[slot[k], 1] = c
                slot[k] += 1
                sums[k, 0] += r
                sums[k, 1] += c
    # Integer sums are exact, so sum / size is the float numpy's mean(axis=0) gives.
    centroids = np.empty((count, 2), dtype=np.float64)
    for k in range(count):
        centroids[k, 0] = np.float64(sums[k, 0]) / sizes[k]
        centroids[k, 1] = np.float64(sums[k, 1]) / sizes[k]
    return cells, sizes, centroids


def frontier_groups(
    collapsed: np.ndarray, min_size: int = DEFAULT_MIN_GROUP_CELLS
) -> list[FrontierGroup]:
    """The 8-connected groups of frontier cells with at least min_size cells.

    collapsed: (rows, cols) int8. Sorted by size, largest first, then by the
    row-major position of each group's first cell, so the order is deterministic.
    """
    if min_size < 1:
        raise ValueError(f"min_size must be >= 1, got {min_size}")
    mask = np.ascontiguousarray(frontier_cells(collapsed))
    cells, sizes, centroids = _grouped_8_connected(mask)
    start = np.concatenate([[0], np.cumsum(sizes)])
    # Labels already follow first-cell order; a stable sort by size keeps it as tie-break.
    kept = [k for k in np.argsort(-sizes, kind="stable") if sizes[k] >= min_size]
    groups = []
    for k in kept:
        group_cells = cells[start[k] : start[k + 1]]
        group_cells.setflags(write=False)
        centroid = (float(centroids[k, 0]), float(centroids[k, 1]))
        groups.append(FrontierGroup(group_cells, centroid))
    return groups


def choose_frontier_goal(
    groups: list[FrontierGroup],
    traversable: np.ndarray,
    costs: np.ndarray,
    snap_radius_cells: float = DEFAULT_SNAP_RADIUS_CELLS,
) -> list[FrontierGoal]:
    """Reachable goals for the groups, nearest by path length first.

    Each group's centroid is snapped to the Euclidean-nearest cell that is
    traversable and reachable (finite cost) within snap_radius_cells; groups
    with no such cell are left out. traversable: (rows, cols) bool; costs:
    (rows, cols) float64 path lengths in metres from the robot (path_costs).
    Ties in cost go to the lower group index.
    """
    traversable = np.asarray(traversable, dtype=np.bool_)
    costs = np.asarray(costs, dtype=np.float64)
    if traversable.shape != costs.shape:
        raise ValueError(f"traversable {traversable.shape} and costs {costs.shape} differ")
    centres = np.array([group.centroid_rc for group in groups], dtype=np.float64)
    found = nearest_reachable_each(traversable, costs, centres, snap_radius_cells)
    goals = [
        FrontierGoal(index, (int(r), int(c)), float(costs[r, c]))
        for index, (r, c) in enumerate(found)
        if r >= 0
    ]
    goals.sort(key=lambda goal: (goal.cost_m, goal.group_index))
    return goals
