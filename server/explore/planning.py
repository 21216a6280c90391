"""Path costs on the inflated collapsed grid: clearance, Dijkstra, A*, candidate cells."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from server.explore.distance import squared_distance_to_mask
from server.explore.geometry import FREE

# The move model of every search here: 8-connected, octile step costs of 1 and
# sqrt(2) cells, and a diagonal step only when both straight cells it passes
# between are traversable (no corner cutting). A cost is kept as straight +
# diagonal * SQRT2 from integer step counts, so it is the same float however
# the path that realises it was found (A* and Dijkstra agree exactly).
SQRT2 = math.sqrt(2.0)


def traversable_mask(collapsed: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells a robot of the given radius can stand on.

    collapsed: (rows, cols) int8 of FREE / OCCUPIED / UNKNOWN. A cell is
    traversable when it is FREE and its centre is strictly farther than
    radius_cells from the centre of every non-FREE cell. Cells outside the grid
    count as non-FREE (the robot has no map there), so a border cell is
    traversable only for radius_cells < 1. Returns (rows, cols) bool.

    Pass a radius rounded to what is meant: 0.15 m / 0.05 m is 2.9999999999999996.
    """
    collapsed = np.asarray(collapsed)
    if collapsed.ndim != 2:
        raise ValueError(f"collapsed grid must be 2-D, got shape {collapsed.shape}")
    if not radius_cells >= 0:
        raise ValueError(f"radius_cells must be >= 0, got {radius_cells}")
    free = np.ascontiguousarray(collapsed == FREE)
    if free.size == 0:
        return free
    # Every cell lies within max(rows, cols) + 1 columns of the blocked ring outside the grid,
    # so a larger radius blocks everything and the scan need not reach farther.
    radius = min(float(radius_cells), max(free.shape) + 1.0)
    # Squared distances are exact integers: d^2 > radius^2 exactly when d^2 > floor(radius^2).
    return _clear_of_blocked(free, math.floor(radius), math.floor(radius * radius))


@njit(cache=True, nogil=True)
def _clear_of_blocked(free, reach, limit_sq):
    """free cells whose squared distance to every non-free cell (outside included) is
    above limit_sq, an integer.

    Only blocked cells within `reach` = floor(radius) rows and columns can be that near, so
    the rows to the nearest blocked cell up or down each column (capped past reach), then a
    scan over the 2 reach + 1 neighbouring columns, give the exact squared clearance that
    matters: a full distance transform's answer for a fraction of its work. Every loop runs
    along a row, so it vectorizes.
    """
    rows, cols = free.shape
    far = reach + 1
    width = cols + 2 * reach
    # vertical[r, reach + c]: rows from (r, c) to the nearest blocked cell in its column,
    # the rows and columns outside the grid being blocked.
    vertical = np.zeros((rows, width), dtype=np.int32)
    above = np.zeros(width, dtype=np.int32)
    for r in range(rows):
        line = vertical[r]
        for c in range(cols):
            line[reach + c] = min(above[reach + c] + 1, far) * np.int32(free[r, c])
        above = line
    bottom = vertical[rows - 1]
    for c in range(reach, reach + cols):
        bottom[c] = min(bottom[c], 1)
    for r in range(rows - 2, -1, -1):
        line = vertical[r]
        below = vertical[r + 1]
        for c in range(reach, reach + cols):
            line[c] = min(line[c], below[c] + 1)
    out = np.empty((rows, cols), dtype=np.uint8)
    squared = np.empty(width, dtype=np.int32)
    for r in range(rows):
        line = vertical[r]
        for c in range(width):
            squared[c] = line[c] * line[c]
        row_out = out[r]
        for c in range(cols):
            row_out[c] = free[r, c]
        for dc in range(-reach, reach + 1):
            room = limit_sq - dc * dc
            shifted = squared[reach + dc : reach + dc + cols]
            for c in range(cols):
                row_out[c] &= np.uint8(shifted[c] > room)
    return out.view(np.bool_)


# --- kernels on a flat state array padded with one blocked ring, so neighbour
# steps are fixed offsets with no bounds checks. Arrays are kept few and small
# (each call's fresh pages cost about as much as the search), and queues are
# sized up front: an array reassigned inside the loop makes numba 4x slower. ---

_BLOCKED = 0
_OPEN = 1
_SETTLED = 2


@njit(cache=True, nogil=True)
def _padded_state(traversable):
    """(rows + 2) * (cols + 2) flat uint8, _OPEN where traversable, else _BLOCKED;
    and the number of open cells."""
    rows, cols = traversable.shape
    width = cols + 2
    state = np.zeros((rows + 2) * width, dtype=np.uint8)
    n_open = 0
    for r in range(rows):
        base = (r + 1) * width + 1
        for c in range(cols):
            if traversable[r, c]:
                state[base + c] = _OPEN
                n_open += 1
    return state, n_open


@njit(cache=True, nogil=True)
def _offsets(width):
    """Flat steps (4 straight, then 4 diagonal) and, per diagonal, the two straight
    cells it passes between; both must be traversable (no corner cutting)."""
    step = np.array([width, -width, 1, -1, width + 1, width - 1, -width + 1, -width - 1])
    side_a = np.array([0, 0, 0, 0, width, width, -width, -width])
    side_b = np.array([0, 0, 0, 0, 1, -1, 1, -1])
    return step, side_a, side_b


@njit(cache=True, nogil=True)
def _step_cost(m, to_state, side_a_state, side_b_state, su, du):
    """The move model for move m (see _offsets) from a cell reached in su straight and du
    diagonal steps, given the states of the cell it reaches and of the two cells a diagonal
    passes between: (cost in cells, diagonal steps) there; cost +inf where the cell is not
    open or the diagonal would cut a corner."""
    if to_state != _OPEN:
        return np.inf, du
    if m < 4:
        return (su + 1) + du * SQRT2, du
    if side_a_state != _BLOCKED and side_b_state != _BLOCKED:
        return su + (du + 1) * SQRT2, du + 1
    return np.inf, du


@njit(cache=True, nogil=True)
def _dijkstra(traversable, start_r, start_c, resolution_m):
    """Cost in metres from the start to every cell, (rows, cols) float64, +inf unreached.

    Dinitz's bucket Dijkstra: with buckets one cell wide (the cheapest step),
    no cell in the lowest bucket can improve another, so each bucket is
    settled in any order. Keys span under three buckets; four rotate. A bucket
    holds a cell at most once, so n_open + 1 entries each suffice. The result
    is a view into a padded buffer.
    """
    rows, cols = traversable.shape
    width = cols + 2
    state, n_open = _padded_state(traversable)
    n = state.shape[0]
    step, side_a, side_b = _offsets(width)
    cost_padded = np.full((rows + 2, width), np.inf)
    cost = cost_padded.reshape(n)
    # cost = straight + diagonal * SQRT2; straight is recovered by rounding.
    diagonal = np.zeros(n, dtype=np.int32)
    bucket = np.empty((4, n_open + 1), dtype=np.int32)
    settled = np.empty(n_open, dtype=np.int32)
    n_settled = 0
    count = np.zeros(4, dtype=np.int64)
    start = (start_r + 1) * width + start_c + 1
    cost[start] = 0.0
    bucket[0, 0] = start
    count[0] = 1
    pending = 1
    level = 0
    while pending > 0:
        b = level & 3
        while count[b] > 0:
            count[b] -= 1
            pending -= 1
            # Cell ids are unsigned where they index, so numba skips negative-index
            # wraparound; steps stay signed until added.
            u = np.int64(bucket[b, count[b]])
            uu = uint64(u)
            if state[uu] == _SETTLED or int(cost[uu]) != level:
                continue  # stale entry: u was settled, or improved into a lower bucket
            state[uu] = _SETTLED
            settled[n_settled] = u
            n_settled += 1
            du = diagonal[uu]
            su = round(cost[uu] - du * SQRT2)
            for m in range(8):
                v = uint64(u + step[m])
                c_new, d = _step_cost(
                    m, state[v], state[uint64(u + side_a[m])], state[uint64(u + side_b[m])], su, du
                )
                if c_new < cost[v]:
                    # Entries name cells, not keys: a cell already in its new bucket stays put.
                    moved = cost[v] == np.inf or int(cost[v]) != int(c_new)
                    cost[v] = c_new
                    diagonal[v] = d
                    if moved:
                        target = int(c_new) & 3
                        bucket[target, count[target]] = v
                        count[target] += 1
                        pending += 1
        level += 1
    # Only settled cells hold a finite cost; the rest stay +inf in metres too.
    for i in range(n_settled):
        cost[settled[i]] *= resolution_m
    return cost_padded[1:-1, 1:-1]


@njit(cache=True, nogil=True)
def _octile(u, goal_r, goal_c, width):
    """Octile distance in cells from flat padded cell u: admissible and consistent."""
    dr = abs(u // width - goal_r)
    dc = abs(u % width - goal_c)
    lo = min(dr, dc)
    return (max(dr, dc) - lo) + lo * SQRT2


@njit(cache=True, nogil=True)
def _heap_push(keys, nodes, size, key, node):
    """Insert into a binary min-heap of the given size (capacity is the caller's)."""
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        nodes[i] = nodes[parent]
        i = parent
    keys[i] = key
    nodes[i] = node


@njit(cache=True, nogil=True)
def _heap_pop(keys, nodes, size):
    """Remove the minimum of a binary min-heap of the given size; returns (key, node)."""
    top_key = keys[0]
    top_node = nodes[0]
    size -= 1
    key = keys[size]
    node = nodes[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        keys[i] = keys[child]
        nodes[i] = nodes[child]
        i = child
    if size > 0:
        keys[i] = key
        nodes[i] = node
    return top_key, top_node


@njit(cache=True, nogil=True)
def _astar(traversable, start_r, start_c, goal_r, goal_c):
    """A* from start to goal; returns the (n, 2) int64 path, (0, 2) if unreachable.

    The heuristic is consistent, so a closed set is exact: each cell is expanded
    once and pushes 8 entries at most, which sizes the heap.
    """
    cols = traversable.shape[1]
    width = cols + 2
    state, n_open = _padded_state(traversable)
    n = state.shape[0]
    step, side_a, side_b = _offsets(width)
    cost = np.full(n, np.inf)
    diagonal = np.zeros(n, dtype=np.int32)
    parent = np.full(n, -1, dtype=np.int32)
    keys = np.empty(8 * n_open + 1)
    nodes = np.empty(8 * n_open + 1, dtype=np.int32)
    start = (start_r + 1) * width + start_c + 1
    goal = (goal_r + 1) * width + goal_c + 1
    gr = goal_r + 1
    gc = goal_c + 1
    cost[start] = 0.0
    _heap_push(keys, nodes, 0, _octile(start, gr, gc, width), start)
    size = 1
    while size > 0:
        _, u = _heap_pop(keys, nodes, size)
        size -= 1
        if u == goal:
            break
        if state[u] == _SETTLED:
            continue  # a stale entry, pushed before u's cost last improved
        state[u] = _SETTLED
        du = diagonal[u]
        su = round(cost[u] - du * SQRT2)
        for m in range(8):
            v = u + step[m]
            c_new, d = _step_cost(m, state[v], state[u + side_a[m]], state[u + side_b[m]], su, du)
            if c_new < cost[v]:
                cost[v] = c_new
                diagonal[v] = d
                parent[v] = u
                _heap_push(keys, nodes, size, c_new + _octile(v, gr, gc, width), v)
                size += 1
    if cost[goal] == np.inf:
        return np.empty((0, 2), dtype=np.int64)
    length = 1
    u = goal
    while parent[u] >= 0:
        u = parent[u]
        length += 1
    path = np.empty((length, 2), dtype=np.int64)
    u = goal
    for i in range(length - 1, -1, -1):
        path[i, 0] = u // width - 1
        path[i, 1] = u % width - 1
        u = parent[u]
    return path


def _check_cell(traversable: np.ndarray, cell, what: str) -> tuple[int, int]:
    r, c = int(cell[0]), int(cell[1])
    rows, cols = traversable.shape
    if not (0 <= r < rows and 0 <= c < cols):
        raise ValueError(f"{what} cell {(r, c)} is outside the {rows}x{cols} grid")
    return r, c


def _check_resolution(resolution_m: float) -> None:
    if not resolution_m > 0:
        raise ValueError(f"resolution_m must be positive, got {resolution_m}")


def _as_traversable(traversable: np.ndarray) -> np.ndarray:
    traversable = np.ascontiguousarray(traversable, dtype=np.bool_)
    if traversable.ndim != 2:
        raise ValueError(f"traversable mask must be 2-D, got shape {traversable.shape}")
    if (traversable.shape[0] + 2) * (traversable.shape[1] + 2) >= 2**31:
        raise ValueError(f"grid {traversable.shape} too large for int32 cell ids")
    return traversable


def path_costs(traversable: np.ndarray, start: tuple[int, int], resolution_m: float) -> np.ndarray:
    """Shortest path length, in metres, from start to every cell (Dijkstra).

    traversable: (rows, cols) bool; start: (row, col) inside the grid. Returns
    (rows, cols) float64: 0 at the start, +inf where unreachable, and +inf
    everywhere when the start itself is not traversable. The array is a view
    into a padded buffer (not C-contiguous), which saves a copy per call.
    """
    _check_resolution(resolution_m)
    traversable = _as_traversable(traversable)
    r, c = _check_cell(traversable, start, "start")
    if not traversable[r, c]:
        return np.full(traversable.shape, np.inf)
    return _dijkstra(traversable, r, c, float(resolution_m))


def astar_path(
    traversable: np.ndarray, start: tuple[int, int], goal: tuple[int, int], resolution_m: float
) -> np.ndarray:
    """Shortest path from start to goal inclusive (A*, octile heuristic).

    Returns (n, 2) int64 (row, col) cells, consecutive 8-neighbours; (0, 2) when
    the goal is unreachable or either end is not traversable. Its
    path_length_m equals path_costs(traversable, start, resolution_m)[goal].
    resolution_m (m per cell) does not change the path; it is checked like path_costs does.
    """
    _check_resolution(resolution_m)
    traversable = _as_traversable(traversable)
    sr, sc = _check_cell(traversable, start, "start")
    gr, gc = _check_cell(traversable, goal, "goal")
    if not (traversable[sr, sc] and traversable[gr, gc]):
        return np.empty((0, 2), dtype=np.int64)
    return _astar(traversable, sr, sc, gr, gc)


def path_length_m(path_cells: np.ndarray, resolution_m: float) -> float:
    """Length in metres of a polyline through cell centres.

    path_cells: (n, 2) int (row, col). Straight and diagonal unit steps are
    counted and converted like path_costs does, so an A* path's length equals
    its Dijkstra cost exactly; longer steps add their Euclidean length.
    """
    path = np.asarray(path_cells, dtype=np.int64).reshape(-1, 2)
    if len(path) < 2:
        return 0.0
    step = np.abs(np.diff(path, axis=0))
    straight = int(np.count_nonzero(step.sum(axis=1) == 1))
    unit_diagonal = (step[:, 0] == 1) & (step[:, 1] == 1)
    diagonal = int(np.count_nonzero(unit_diagonal))
    longer = step.max(axis=1) > 1
    other = float(np.hypot(step[longer, 0], step[longer, 1]).sum()) if longer.any() else 0.0
    return ((straight + diagonal * SQRT2) + other) * resolution_m


def nearest_traversable(
    traversable: np.ndarray, cell: tuple[float, float], max_radius_cells: float
) -> tuple[int, int] | None:
    """The traversable cell whose centre is nearest to cell, within max_radius_cells.

    cell: (row, col) in cell units, integer or not (a centroid), may lie outside
    the grid. Lets a robot whose own cell is in the inflated zone still plan.
    Ties go to the smallest (row, col). None when no traversable cell is within
    the radius (inclusive).
    """
    traversable = _as_traversable(traversable)
    if not max_radius_cells >= 0:
        raise ValueError(f"max_radius_cells must be >= 0, got {max_radius_cells}")
    centre = np.array([[float(cell[0]), float(cell[1])]])
    found = np.empty((1, 2), dtype=np.int64)
    _nearest_each(traversable, np.zeros((1, 1)), False, centre, float(max_radius_cells), found)
    return None if found[0, 0] < 0 else (int(found[0, 0]), int(found[0, 1]))


@njit(cache=True, nogil=True)
def _nearest_each(traversable, costs, reachable_only, centres, max_radius_cells, out):
    """Per centre (k, 2) of (row, col): the traversable cell (of finite cost, if
    reachable_only) nearest to it within the radius (inclusive), ties to the smallest
    (row, col); out (k, 2), -1 if none.

    The window has one cell of slack around the disc: the distance test has the last word.
    """
    rows, cols = traversable.shape
    radius_sq = max_radius_cells * max_radius_cells
    for k in range(centres.shape[0]):
        cr, cc = centres[k, 0], centres[k, 1]
        out[k, 0] = -1
        out[k, 1] = -1
        best = np.inf
        r0 = max(0, math.ceil(cr - max_radius_cells) - 1)
        r1 = min(rows, math.floor(cr + max_radius_cells) + 2)
        c0 = max(0, math.ceil(cc - max_radius_cells) - 1)
        c1 = min(cols, math.floor(cc + max_radius_cells) + 2)
        for r in range(r0, r1):
            dr = r - cr
            for c in range(c0, c1):
                if not traversable[r, c] or (reachable_only and not costs[r, c] < np.inf):
                    continue
                dc = c - cc
                d_sq = dr * dr + dc * dc
                # Row-major order and a strict test: the first of equals is the smallest.
                if d_sq <= radius_sq and d_sq < best:
                    best = d_sq
                    out[k, 0] = r
                    out[k, 1] = c


def nearest_reachable_each(
    traversable: np.ndarray, costs: np.ndarray, centres: np.ndarray, max_radius_cells: float
) -> np.ndarray:
    """nearest_traversable for many centres (k, 2) at once, among the cells that are also
    reachable (finite costs, (rows, cols) float64). Returns (k, 2) int64, -1 where none."""
    traversable = _as_traversable(traversable)
    if not max_radius_cells >= 0:
        raise ValueError(f"max_radius_cells must be >= 0, got {max_radius_cells}")
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    found = np.empty((len(centres), 2), dtype=np.int64)
    _nearest_each(traversable, costs, True, centres, float(max_radius_cells), found)
    return found


def candidate_cells(traversable: np.ndarray, stride: int) -> np.ndarray:
    """Traversable cells whose row and col are both multiples of stride, row-major.

    traversable: (rows, cols) bool; stride >= 1. Returns (n, 2) int64 (row, col).
    """
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    traversable = _as_traversable(traversable)
    return (np.argwhere(traversable[::stride, ::stride]) * stride).astype(np.int64)


def skeleton_cells(traversable: np.ndarray, stride: int) -> np.ndarray:
    """Cells on the skeleton of the traversable space, at most one per stride x stride block
    (the one farthest from untraversable cells), row-major by block.

    A traversable cell is on the skeleton when its clearance (its distance to the nearest
    untraversable cell, outside the grid included) is a ridge: along its row, its column
    or a diagonal it is at least both neighbours' and above one of them. A corridor's
    skeleton is its centre line; a room's runs from its middle to its corners.
    traversable: (rows, cols) bool; stride >= 1. Returns (n, 2) int64 (row, col).
    """
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    traversable = _as_traversable(traversable)
    if not traversable.any():
        return np.zeros((0, 2), np.int64)
    clearance = squared_distance_to_mask(~np.pad(traversable, 1))
    rows, cols = traversable.shape
    centre = clearance[1:-1, 1:-1]
    ridge = np.zeros(traversable.shape, np.bool_)
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        before = clearance[1 - dr : rows + 1 - dr, 1 - dc : cols + 1 - dc]
        after = clearance[1 + dr : rows + 1 + dr, 1 + dc : cols + 1 + dc]
        ridge |= (centre >= before) & (centre >= after) & ((centre > before) | (centre > after))
    ridge &= traversable
    r, c = np.nonzero(ridge)
    blocks_per_row = math.ceil(cols / stride)
    block = (r // stride) * blocks_per_row + c // stride
    # Per block, the cell of greatest clearance: sort by block, then clearance descending.
    order = np.lexsort((-centre[r, c], block))
    first = np.ones(len(order), np.bool_)
    first[1:] = block[order][1:] != block[order][:-1]
    keep = order[first]
    return np.stack([r[keep], c[keep]], axis=1).astype(np.int64)
