"""Yamauchi frontiers: free cells next to unknown ones, grouped and ranked by path cost."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from server.explore.geometry import FREE, UNKNOWN
from server.explore.planning import nearest_traversable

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
    unknown = np.pad(collapsed == UNKNOWN, 1, constant_values=False)
    next_to_unknown = (
        unknown[:-2, 1:-1] | unknown[2:, 1:-1] | unknown[1:-1, :-2] | unknown[1:-1, 2:]
    )
    return (collapsed == FREE) & next_to_unknown


@njit(cache=True, nogil=True)
def _label_8_connected(mask):
    """Labels of the 8-connected components of mask, numbered in row-major order
    of their first cell. mask: (rows, cols) bool. Returns ((rows, cols) int64
    with -1 off the mask, number of components)."""
    rows, cols = mask.shape
    labels = np.full((rows, cols), -1, dtype=np.int64)
    queue_r = np.empty(rows * cols, dtype=np.int64)
    queue_c = np.empty(rows * cols, dtype=np.int64)
    count = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if not mask[r0, c0] or labels[r0, c0] >= 0:
                continue
            labels[r0, c0] = count
            queue_r[0] = r0
            queue_c[0] = c0
            head = 0
            tail = 1
            while head < tail:
                r = queue_r[head]
                c = queue_c[head]
                head += 1
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        nr = r + dr
                        nc = c + dc
                        if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                            continue
                        if mask[nr, nc] and labels[nr, nc] < 0:
                            labels[nr, nc] = count
                            queue_r[tail] = nr
                            queue_c[tail] = nc
                            tail += 1
            count += 1
    return labels, count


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
    labels, count = _label_8_connected(mask)
    if count == 0:
        return []
    rows, cols = np.nonzero(mask)
    labels_of_cells = labels[rows, cols]
    # Stable sort on labels keeps every group's cells in row-major order.
    order = np.argsort(labels_of_cells, kind="stable")
    cells = np.stack([rows, cols], axis=1).astype(np.int64)[order]
    sizes = np.bincount(labels_of_cells, minlength=count)
    per_label = np.split(cells, np.cumsum(sizes)[:-1])
    # Labels already follow first-cell order; a stable sort by size keeps it as tie-break.
    kept = [k for k in np.argsort(-sizes, kind="stable") if sizes[k] >= min_size]
    groups = []
    for k in kept:
        group_cells = per_label[k]
        group_cells.setflags(write=False)
        centroid = group_cells.mean(axis=0)
        groups.append(FrontierGroup(group_cells, (float(centroid[0]), float(centroid[1]))))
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
    reachable = traversable & np.isfinite(costs)
    goals = []
    for index, group in enumerate(groups):
        cell = nearest_traversable(reachable, group.centroid_rc, snap_radius_cells)
        if cell is not None:
            goals.append(FrontierGoal(index, cell, float(costs[cell])))
    goals.sort(key=lambda goal: (goal.cost_m, goal.group_index))
    return goals
