"""Frontier cells, their 8-connected groups and goal ranking, on hand-drawn grids.

Pictures are drawn as the map is seen: the first line is the top row (the
highest row index). '.' FREE, '#' OCCUPIED, '?' UNKNOWN, 'F' a FREE cell
expected on the frontier, 'S' the robot (FREE).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from server.explore.frontier import (
    FrontierGoal,
    choose_frontier_goal,
    frontier_cells,
    frontier_groups,
)
from server.explore.geometry import FREE, OCCUPIED, UNKNOWN
from server.explore.planning import path_costs, traversable_mask

RES = 0.05


def picture(text: str) -> np.ndarray:
    lines = [line.strip() for line in text.strip().splitlines()]
    return np.array([list(line) for line in lines[::-1]])


def collapsed_of(text: str) -> np.ndarray:
    chars = picture(text)
    grid = np.full(chars.shape, FREE, dtype=np.int8)
    grid[chars == "#"] = OCCUPIED
    grid[chars == "?"] = UNKNOWN
    return grid


def cell_of(text: str, marker: str) -> tuple[int, int]:
    return tuple(int(i) for i in np.argwhere(picture(text) == marker)[0])


TWO_FRONTIERS = """
    ???F....
    ???F....
    FFF...FF
    .....F??
    """


def test_frontier_cells_hand_drawn():
    got = frontier_cells(collapsed_of(TWO_FRONTIERS))
    assert got.dtype == np.bool_
    np.testing.assert_array_equal(got, picture(TWO_FRONTIERS) == "F")


def test_occupied_cells_and_the_grid_edge_make_no_frontier():
    collapsed = collapsed_of(
        """
        ?#...
        ?#...
        ?#...
        """
    )
    assert not frontier_cells(collapsed).any()


def test_groups_are_8_connected_sorted_by_size():
    groups = frontier_groups(collapsed_of(TWO_FRONTIERS), min_size=1)
    assert [g.size for g in groups] == [5, 3]
    # The diagonal steps join (row 2, col 3) to (row 1, col 2) and (row 1, col 6)
    # to (row 0, col 5). Cells are row-major within a group.
    assert groups[0].cells.tolist() == [[1, 0], [1, 1], [1, 2], [2, 3], [3, 3]]
    assert groups[1].cells.tolist() == [[0, 5], [1, 6], [1, 7]]
    assert groups[0].centroid_rc == (8 / 5, 9 / 5)
    assert groups[1].centroid_rc == pytest.approx((2 / 3, 6.0))
    assert groups[0].cells.dtype == np.int64
    with pytest.raises(ValueError):
        groups[0].cells[0, 0] = 9  # read-only


def test_min_size_drops_small_groups():
    groups = frontier_groups(collapsed_of(TWO_FRONTIERS))  # default min_size 5
    assert [g.size for g in groups] == [5]
    assert frontier_groups(collapsed_of(TWO_FRONTIERS), min_size=6) == []


def test_equal_sizes_are_ordered_by_first_cell():
    collapsed = collapsed_of(
        """
        ?.....?
        ?.....?
        """
    )
    groups = frontier_groups(collapsed, min_size=1)
    assert [g.cells.tolist() for g in groups] == [[[0, 1], [1, 1]], [[0, 5], [1, 5]]]


def test_no_unknown_means_no_groups():
    assert frontier_groups(np.zeros((4, 4), dtype=np.int8), min_size=1) == []


CORRIDOR = """
    ############
    ?.......S..?
    ############
    """


def test_goals_are_ranked_by_path_cost():
    collapsed = collapsed_of(CORRIDOR)
    traversable = traversable_mask(collapsed, 0.0)
    costs = path_costs(traversable, cell_of(CORRIDOR, "S"), RES)
    groups = frontier_groups(collapsed, min_size=1)
    # Both groups have one cell: the left one comes first.
    assert [g.cells.tolist() for g in groups] == [[[1, 1]], [[1, 10]]]
    goals = choose_frontier_goal(groups, traversable, costs)
    assert goals == [
        FrontierGoal(1, (1, 10), pytest.approx(2 * RES)),
        FrontierGoal(0, (1, 1), pytest.approx(7 * RES)),
    ]
    group_index, goal_cell, cost_m = goals[0]
    assert (group_index, goal_cell) == (1, (1, 10))
    assert cost_m == costs[goal_cell]


ROOM = """
    ??????????
    ..........
    ..........
    ..........
    ..........
    ....S.....
    ..........
    ##########
    """


def test_centroid_snaps_to_the_nearest_reachable_traversable_cell():
    collapsed = collapsed_of(ROOM)
    traversable = traversable_mask(collapsed, 1.0)
    costs = path_costs(traversable, cell_of(ROOM, "S"), RES)
    (group,) = frontier_groups(collapsed)
    assert group.centroid_rc == (6.0, 4.5)
    # Radius 1 excludes the frontier row itself (next to unknown) and the
    # columns at the grid's edge; (5, 4) and (5, 5) tie at 1.118, (5, 4) wins.
    (goal,) = choose_frontier_goal([group], traversable, costs)
    assert goal.goal_cell == (5, 4)
    assert goal.cost_m == pytest.approx(3 * RES)
    assert choose_frontier_goal([group], traversable, costs, snap_radius_cells=1.0) == []


def test_groups_behind_a_wall_snap_to_reachable_cells_or_are_dropped():
    text = """
        ???????????
        ...#.......
        ...#.......
        ...#.S.....
        ###########
        """
    collapsed = collapsed_of(text)
    traversable = traversable_mask(collapsed, 0.0)
    costs = path_costs(traversable, cell_of(text, "S"), RES)
    groups = frontier_groups(collapsed, min_size=3)
    assert [g.size for g in groups] == [7, 3]
    assert groups[1].centroid_rc == (3.0, 1.0)  # left of the wall
    goals = choose_frontier_goal(groups, traversable, costs, snap_radius_cells=2.0)
    # The left group's reachable cells are all over 2 cells away: dropped.
    assert [g.group_index for g in goals] == [0]
    assert goals[0].goal_cell == (3, 7)
    goals = choose_frontier_goal(groups, traversable, costs, snap_radius_cells=3.0)
    # With 3 cells it snaps across the wall to (3, 4), the nearest reachable cell,
    # 1 + sqrt(2) from S: nearer than the right group's (3, 7), 2 sqrt(2) away.
    assert [(g.group_index, g.goal_cell) for g in goals] == [(1, (3, 4)), (0, (3, 7))]
    assert [g.cost_m for g in goals] == pytest.approx([(1 + 2**0.5) * RES, 2 * 2**0.5 * RES])


def test_goal_inputs_must_agree_in_shape():
    with pytest.raises(ValueError, match="differ"):
        choose_frontier_goal([], np.ones((2, 2), bool), np.zeros((2, 3)))


@settings(deadline=None, max_examples=200)
@given(
    st.tuples(st.integers(1, 9), st.integers(1, 9)).flatmap(
        lambda shape: arrays(np.int8, shape, elements=st.sampled_from([-1, 0, 0, 1]))
    )
)
def test_groups_partition_the_frontier_into_8_connected_components(collapsed):
    mask = frontier_cells(collapsed)
    rows, cols = collapsed.shape
    for r in range(rows):
        for c in range(cols):
            neighbours = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))]
            next_to_unknown = any(
                0 <= nr < rows and 0 <= nc < cols and collapsed[nr, nc] == UNKNOWN
                for nr, nc in neighbours
            )
            assert mask[r, c] == (collapsed[r, c] == FREE and next_to_unknown)
    groups = frontier_groups(collapsed, min_size=1)
    label = np.full(collapsed.shape, -1)
    for k, group in enumerate(groups):
        assert (label[group.cells[:, 0], group.cells[:, 1]] == -1).all()
        label[group.cells[:, 0], group.cells[:, 1]] = k
    assert np.array_equal(label >= 0, mask)
    for r, c in np.argwhere(mask):
        # No frontier neighbour lies in another group, and each group is connected.
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if 0 <= nr < rows and 0 <= nc < cols and mask[nr, nc]:
                    assert label[nr, nc] == label[r, c]
    for group in groups:
        reached = {tuple(group.cells[0])}
        frontier = list(reached)
        members = {tuple(cell) for cell in group.cells}
        while frontier:
            r, c = frontier.pop()
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (r + dr, c + dc) in members and (r + dr, c + dc) not in reached:
                        reached.add((r + dr, c + dc))
                        frontier.append((r + dr, c + dc))
        assert reached == members
    sizes = [g.size for g in groups]
    assert sizes == sorted(sizes, reverse=True)
    for group in groups:
        keys = [tuple(cell) for cell in group.cells]
        assert keys == sorted(keys)  # row-major within a group
        assert group.centroid_rc == tuple(group.cells.mean(axis=0).tolist())  # exactly
    for a, b in itertools.pairwise(groups):
        if a.size == b.size:
            assert tuple(a.cells[0]) < tuple(b.cells[0])
