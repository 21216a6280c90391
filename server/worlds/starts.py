"""Robot start poses: checking given ones and choosing defaults, on the ground-truth grid.

The move model is the planner's (server.explore.planning): a robot of radius r
stands on a cell when the cell's centre is farther than r from every solid
cell's centre, and moves 8-connected without cutting corners, so two cells are
mutually reachable exactly when they are 4-connected through such cells.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from server.explore.distance import distance_to_mask_cells
from server.explore.geometry import FREE, OCCUPIED, GridGeometry
from server.explore.planning import path_costs, traversable_mask
from server.worlds.errors import WorldError
from server.worlds.model import World

DEFAULT_ROBOT_RADIUS_M = 0.2
# A start whose reachable region is smaller than this is in a closet or a map
# artefact (a speck of free pixels): there is nothing there to explore.
MIN_REGION_M2 = 2.0
# Default starts: this much clearance when the map has it, this far apart.
PREFERRED_CLEARANCE_M = 0.6
START_SEPARATION_M = 1.0
DEFAULT_START_COUNT = 5


def radius_cells(radius_m: float, resolution_m: float) -> float:
    """A radius in cells, rounded so that 0.2 / 0.05 is 4.0 and not 4.000000000000001."""
    return round(radius_m / resolution_m, 9)


def traversable_of(solid: np.ndarray, robot_radius_m: float, resolution_m: float) -> np.ndarray:
    """(rows, cols) bool: cells a robot of that radius can stand on."""
    collapsed = np.where(solid, OCCUPIED, FREE).astype(np.int8)
    return traversable_mask(collapsed, radius_cells(robot_radius_m, resolution_m))


@njit(cache=True, nogil=True)
def label_regions(mask):
    """4-connected components of mask, (rows, cols) int64 labels (-1 off the mask), in
    row-major order of their first cell, and the number of components."""
    rows, cols = mask.shape
    labels = np.full((rows, cols), -1, dtype=np.int64)
    queue = np.empty(rows * cols, dtype=np.int64)
    count = 0
    for start in range(rows * cols):
        r0, c0 = start // cols, start % cols
        if not mask[r0, c0] or labels[r0, c0] >= 0:
            continue
        labels[r0, c0] = count
        head, tail = 0, 1
        queue[0] = start
        while head < tail:
            cell = queue[head]
            head += 1
            r, c = cell // cols, cell % cols
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and mask[rr, cc] and labels[rr, cc] < 0:
                    labels[rr, cc] = count
                    queue[tail] = rr * cols + cc
                    tail += 1
        count += 1
    return labels, count


def default_starts(
    solid: np.ndarray,
    geometry: GridGeometry,
    *,
    count: int = DEFAULT_START_COUNT,
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
) -> tuple[tuple[float, float], ...]:
    """Up to count deterministic starts (cell centres, metres) in the largest traversable region.

    Candidates are that region's cells with PREFERRED_CLEARANCE_M to the nearest
    solid cell, or, when none has it, those within 80 % of the region's best
    clearance. The first start is the candidate nearest the region's centroid;
    the others are the candidates nearest to it by path length that stay
    START_SEPARATION_M from every start chosen so far (a team set down
    together, as in the paper's lab). Empty when no cell is traversable.
    """
    res = geometry.resolution_m
    traversable = traversable_of(solid, robot_radius_m, res)
    labels, n = label_regions(traversable)
    if n == 0:
        return ()
    sizes = np.bincount(labels[labels >= 0], minlength=n)
    region = labels == int(np.argmax(sizes))
    clearance_m = distance_to_mask_cells(solid) * res if solid.any() else np.full(solid.shape, 1e9)
    wanted = region & (clearance_m >= PREFERRED_CLEARANCE_M)
    if not wanted.any():
        wanted = region & (clearance_m >= 0.8 * clearance_m[region].max())
    rows, cols = np.nonzero(wanted)
    rr, cc = np.nonzero(region)
    d2 = (rows - rr.mean()) ** 2 + (cols - cc.mean()) ** 2
    first = int(np.argmin(d2))  # nonzero is row-major: ties go to the smallest (row, col)
    start = (int(rows[first]), int(cols[first]))
    cost = path_costs(traversable, start, res)[rows, cols]
    chosen = [start]
    for i in np.lexsort((cols, rows, cost)):
        if len(chosen) >= count:
            break
        cell = (int(rows[i]), int(cols[i]))
        if all(math.dist(cell, c) * res >= START_SEPARATION_M for c in chosen):
            chosen.append(cell)
    out = []
    for r, c in chosen:
        x, y = geometry.world_from_cell(r, c)
        out.append((round(float(x), 6), round(float(y), 6)))
    return tuple(out)


def check_starts(world: World, starts, robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M) -> None:
    """Raise WorldError naming the first bad start, or return None when all are usable.

    Each start (x, y) in metres, map frame, must be: inside the map; on a free
    cell; with clearance for the robot (its cell traversable: the cell centre
    farther than robot_radius_m from every solid cell's centre); at least two
    radii from every other start; and reachable from the first start over
    traversable cells. The first start's region must hold at least
    MIN_REGION_M2 of traversable cells, or there is nothing to explore.
    """
    geometry = world.geometry
    res = geometry.resolution_m
    starts = [tuple(float(v) for v in s) for s in starts]
    if not starts:
        raise WorldError(f"world '{world.name}': no start given")
    traversable = traversable_of(world.solid, robot_radius_m, res)
    clearance_m = None
    cells = []
    for i, (x, y) in enumerate(starts):
        where = f"start {i} ({x:.2f}, {y:.2f})"
        if not (math.isfinite(x) and math.isfinite(y)):
            raise WorldError(f"{where}: not a finite position")
        r, c = geometry.cell_of_point(x, y)
        if not geometry.contains(r, c):
            x0, y0 = geometry.origin_x_m, geometry.origin_y_m
            x1, y1 = x0 + geometry.cols * res, y0 + geometry.rows * res
            raise WorldError(
                f"{where}: outside the map of '{world.name}' "
                f"(x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f} m)"
            )
        if world.solid[r, c]:
            raise WorldError(f"{where}: inside a wall or obstacle of '{world.name}'")
        if not traversable[r, c]:
            if clearance_m is None:
                clearance_m = distance_to_mask_cells(world.solid) * res
            to_wall = clearance_m[r, c]
            to_edge = min(r + 1, c + 1, geometry.rows - r, geometry.cols - c) * res
            if to_edge < to_wall:
                raise WorldError(
                    f"{where}: too close to the edge of the map of '{world.name}': "
                    f"{to_edge:.2f} m, the robot needs more than its radius "
                    f"{robot_radius_m:.2f} m"
                )
            raise WorldError(
                f"{where}: too close to a wall: clearance {to_wall:.2f} m, "
                f"the robot needs more than its radius {robot_radius_m:.2f} m"
            )
        for j, (xj, yj) in enumerate(starts[:i]):
            if math.hypot(x - xj, y - yj) < 2 * robot_radius_m:
                raise WorldError(
                    f"{where}: overlaps start {j} ({xj:.2f}, {yj:.2f}); "
                    f"robots need {2 * robot_radius_m:.2f} m between centres"
                )
        cells.append((r, c))
    reach = np.isfinite(path_costs(traversable, cells[0], res))
    area_m2 = float(reach.sum()) * res * res
    if area_m2 < MIN_REGION_M2:
        x, y = starts[0]
        raise WorldError(
            f"start 0 ({x:.2f}, {y:.2f}): its reachable region is only {area_m2:.2f} m2, "
            f"under the {MIN_REGION_M2:.0f} m2 worth exploring"
        )
    for i, (r, c) in enumerate(cells[1:], start=1):
        if not reach[r, c]:
            x, y = starts[i]
            raise WorldError(
                f"start {i} ({x:.2f}, {y:.2f}): unreachable from start 0 "
                f"({starts[0][0]:.2f}, {starts[0][1]:.2f}) for a robot of radius "
                f"{robot_radius_m:.2f} m"
            )


def team_starts(
    world: World,
    starts,
    count: int,
    *,
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
) -> tuple[tuple[float, float], ...]:
    """`starts` ((x, y) metres, the first one the team's anchor) extended to `count` starts.

    The added starts are cell centres that are traversable for the robot (clearance above
    robot_radius_m), reachable from the first start, START_SEPARATION_M from every other
    start, and nearest the first start by path length (ties by row, then column): the team
    is set down together, as default_starts does. Cells with PREFERRED_CLEARANCE_M are taken
    first; only when they run out do cells closer to a wall come in. Deterministic. The
    given starts are returned first, unchanged; check_starts still judges them. Raises
    WorldError when the anchor is unusable or fewer than `count` starts fit.
    """
    given = [tuple(float(v) for v in s) for s in starts]
    if count <= len(given):
        return tuple(given[:count])
    if not given:
        given = [tuple(map(float, s)) for s in world.starts[:1]]
        if not given:
            why = (
                "it has no free cell, so robots could not stand anywhere"
                if world.solid.all()
                else f"no free cell is clear of walls and the map's edge by the robot's radius "
                f"{robot_radius_m:g} m"
            )
            raise WorldError(f"world '{world.name}' has no default start to place a team by: {why}")
    check_starts(world, given[:1], robot_radius_m)
    geometry = world.geometry
    res = geometry.resolution_m
    traversable = traversable_of(world.solid, robot_radius_m, res)
    anchor = geometry.cell_of_point(*given[0])
    cost = path_costs(traversable, anchor, res)
    clearance_m = distance_to_mask_cells(world.solid) * res
    rows, cols = np.nonzero(np.isfinite(cost))
    roomy = clearance_m[rows, cols] >= PREFERRED_CLEARANCE_M
    order = np.lexsort((cols, rows, cost[rows, cols], ~roomy))
    chosen = list(given)
    for i in order:
        if len(chosen) >= count:
            break
        x, y = geometry.world_from_cell(int(rows[i]), int(cols[i]))
        if all(math.hypot(x - cx, y - cy) >= START_SEPARATION_M for cx, cy in chosen):
            chosen.append((round(float(x), 6), round(float(y), 6)))
    if len(chosen) < count:
        raise WorldError(
            f"world '{world.name}': only {len(chosen)} starts fit {START_SEPARATION_M:.1f} m "
            f"apart in the region of start 0, not {count}"
        )
    return tuple(chosen)
