"""Team starts beyond a world's defaults: free, with clearance, apart, reachable, near the
first start, deterministic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.explore.distance import distance_to_mask_cells
from server.explore.geometry import GridGeometry
from server.explore.planning import path_costs
from server.worlds.builtin import builtin_world
from server.worlds.starts import (
    PREFERRED_CLEARANCE_M,
    START_SEPARATION_M,
    team_starts,
    traversable_of,
)
from server.worlds.world import WorldError, check_starts, load_world, make_world


def room_world():
    """One 3 x 2 m room at 0.1 m, walls one cell thick:

    ################################
    #..............................#   x 0..3, y 0..2
    #..............................#
    ################################
    """
    geometry = GridGeometry(-0.1, -0.1, 0.1, 22, 32)
    solid = np.ones(geometry.shape, dtype=bool)
    solid[1:21, 1:31] = False
    return make_world("room", geometry, solid, posters=(), starts=((0.55, 0.55),))


def _cost_from_first(world, starts, radius_m=0.2):
    res = world.geometry.resolution_m
    traversable = traversable_of(world.solid, radius_m, res)
    cost = path_costs(traversable, world.geometry.cell_of_point(*starts[0]), res)
    return traversable, cost


@pytest.mark.parametrize("name", ["willow", "office"])
def test_twenty_starts_are_free_roomy_apart_reachable_and_near_the_first(name):
    world = load_world(name)
    starts = team_starts(world, world.starts, 20)
    assert len(starts) == 20
    assert starts[: len(world.starts)] == world.starts  # the defaults come first, unchanged
    check_starts(world, starts)  # free, clearance for the radius, reachable from start 0
    traversable, cost = _cost_from_first(world, starts)
    for i, (x, y) in enumerate(starts):
        r, c = world.geometry.cell_of_point(x, y)
        assert not world.solid[r, c] and traversable[r, c]
        assert np.isfinite(cost[r, c])
        for xj, yj in starts[:i]:
            assert math.hypot(x - xj, y - yj) >= START_SEPARATION_M - 1e-9
    added = starts[len(world.starts) :]
    costs = [cost[world.geometry.cell_of_point(x, y)] for x, y in added]
    assert costs == sorted(costs), "placed in order of path length from the first start"
    # Near: 20 robots 1 m apart fit in a disc of a few metres; the farthest is a short walk.
    assert max(costs) <= 12.0
    assert team_starts(world, world.starts, 20) == starts  # deterministic


def test_added_starts_are_the_nearest_roomy_cells_that_keep_apart():
    """Against a brute-force greedy oracle over every roomy reachable cell of a small room."""
    world = room_world()
    starts = team_starts(world, world.starts, 4)
    res = world.geometry.resolution_m
    _, cost = _cost_from_first(world, starts)

    clearance = distance_to_mask_cells(world.solid) * res
    cells = sorted(
        (cost[r, c], r, c)
        for r in range(world.geometry.rows)
        for c in range(world.geometry.cols)
        if np.isfinite(cost[r, c]) and clearance[r, c] >= PREFERRED_CLEARANCE_M
    )
    expected = [world.starts[0]]
    for _, r, c in cells:
        x, y = (float(v) for v in world.geometry.world_from_cell(r, c))
        if len(expected) < 4 and all(math.dist((x, y), s) >= START_SEPARATION_M for s in expected):
            expected.append((round(x, 6), round(y, 6)))
    assert list(starts) == expected


def test_a_full_room_falls_back_to_cells_nearer_walls_then_refuses():
    world = room_world()
    # Roomy cells (0.6 m from every wall's cell centre) fill a 2 x 1 m middle: 4 starts at
    # 1 m; the fifth goes nearer a wall.
    many = team_starts(world, world.starts, 5)
    check_starts(world, many)
    clearance = [
        min(x, 3.0 - x, y, 2.0 - y) for x, y in many
    ]  # the room's walls are at x 0 and 3, y 0 and 2 (cell edges)
    assert min(clearance) < PREFERRED_CLEARANCE_M <= max(clearance)
    with pytest.raises(WorldError, match=r"only 5 starts fit 1.0 m apart .* not 40"):
        team_starts(world, world.starts, 40)


def test_given_starts_anchor_the_team_and_a_bad_anchor_is_named():
    world = builtin_world("office")
    mine = ((2.5, 9.75),)
    starts = team_starts(world, mine, 3)
    assert starts[0] == mine[0] and len(starts) == 3
    assert all(math.dist(s, mine[0]) < 4.0 for s in starts)
    assert team_starts(world, world.starts, 2) == world.starts[:2]
    with pytest.raises(WorldError, match=r"start 0 .* too close to a wall"):
        team_starts(world, ((0.0, 0.0),), 3)
