"""Clearance, Dijkstra, A* and candidates: brute-force oracles and hand-drawn grids.

Pictures are drawn as the map is seen: the first line is the top row (the
highest row index), since row 0 is at the bottom. '.' is traversable, '#' is
not, 'S' and 'G' mark a traversable start and goal.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from server.explore.distance import squared_distance_to_mask
from server.explore.geometry import FREE, OCCUPIED, UNKNOWN
from server.explore.planning import (
    astar_path,
    candidate_cells,
    nearest_reachable_each,
    nearest_traversable,
    path_costs,
    path_length_m,
    skeleton_cells,
    traversable_mask,
)

RES = 0.05
SQRT2 = math.sqrt(2.0)


def picture(text: str) -> np.ndarray:
    """(rows, cols) array of the picture's characters, row 0 = last line."""
    lines = [line.strip() for line in text.strip().splitlines()]
    return np.array([list(line) for line in lines[::-1]])


def markers_of(text: str) -> dict[str, tuple[int, int]]:
    """(row, col) of each 'S' and 'G' in the picture."""
    chars = picture(text)
    return {ch: tuple(int(i) for i in np.argwhere(chars == ch)[0]) for ch in "SG" if ch in text}


def traversable_of(text: str) -> np.ndarray:
    return picture(text) != "#"


def collapsed_of(text: str) -> np.ndarray:
    """'.' FREE, '#' OCCUPIED, '?' UNKNOWN."""
    chars = picture(text)
    grid = np.full(chars.shape, FREE, dtype=np.int8)
    grid[chars == "#"] = OCCUPIED
    grid[chars == "?"] = UNKNOWN
    return grid


def moves(traversable: np.ndarray, r: int, c: int):
    """The move model, written out plainly: (neighbour, cost in cells)."""
    rows, cols = traversable.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            nr, nc = r + dr, c + dc
            if (dr, dc) == (0, 0) or not (0 <= nr < rows and 0 <= nc < cols):
                continue
            if not traversable[nr, nc]:
                continue
            if dr and dc and not (traversable[r + dr, c] and traversable[r, c + dc]):
                continue
            yield (nr, nc), (SQRT2 if dr and dc else 1.0)


def bellman_ford(traversable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    cost = np.full(traversable.shape, np.inf)
    if not traversable[start]:
        return cost
    cost[start] = 0.0
    cells = [tuple(cell) for cell in np.argwhere(traversable)]
    for _ in range(len(cells)):
        changed = False
        for r, c in cells:
            if cost[r, c] == np.inf:
                continue
            for v, step in moves(traversable, r, c):
                if cost[r, c] + step < cost[v] - 1e-12:
                    cost[v] = cost[r, c] + step
                    changed = True
        if not changed:
            break
    return cost * RES


def assert_valid_path(traversable, path, start, goal):
    assert path.dtype == np.int64 and path.shape[1] == 2
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    assert traversable[path[:, 0], path[:, 1]].all()
    for (r, c), (nr, nc) in itertools.pairwise(path):
        assert ((nr, nc), SQRT2 if nr != r and nc != c else 1.0) in list(moves(traversable, r, c))


small_grids = st.tuples(st.integers(1, 7), st.integers(1, 7)).flatmap(
    lambda shape: st.tuples(
        # Mostly traversable, so that paths are long and winding.
        arrays(np.bool_, shape, elements=st.sampled_from([True, True, True, False])),
        st.tuples(st.integers(0, shape[0] - 1), st.integers(0, shape[1] - 1)),
        st.tuples(st.integers(0, shape[0] - 1), st.integers(0, shape[1] - 1)),
    )
)


@settings(deadline=None, max_examples=300)
@given(small_grids)
def test_dijkstra_equals_bellman_ford(case):
    traversable, start, _ = case
    costs = path_costs(traversable, start, RES)
    expected = bellman_ford(traversable, start)
    assert costs.shape == traversable.shape and costs.dtype == np.float64
    assert np.array_equal(np.isinf(costs), np.isinf(expected))
    np.testing.assert_allclose(costs[np.isfinite(costs)], expected[np.isfinite(expected)])


@settings(deadline=None, max_examples=300)
@given(small_grids)
def test_astar_is_a_valid_shortest_path(case):
    traversable, start, goal = case
    costs = path_costs(traversable, start, RES)
    path = astar_path(traversable, start, goal, RES)
    if not np.isfinite(costs[goal]):
        assert path.shape == (0, 2)
        return
    assert_valid_path(traversable, path, start, goal)
    # Exact, not approximate: both count straight and diagonal steps.
    assert path_length_m(path, RES) == costs[goal]


@pytest.mark.parametrize(
    ("text", "expected_cells"),
    [
        ("S....G", 5.0),
        ("S..\n...\n..G", 2 * SQRT2),
        # A wall forces a detour through the bottom row; the diagonals into and
        # out of the gap would cut the wall's corner, so they are straight steps.
        (
            """
            S.#..
            ..#..
            ..#.G
            .....
            """,
            4 + 2 * SQRT2,
        ),
        # The diagonal would pass between S and the '#' below it: go around.
        ("S.\n#G", 2.0),
        ("S#\n.G", 2.0),
        ("S#\n#G", math.inf),
        # A corridor with a bend: no corner is cut, every step is straight.
        (
            """
            #######
            S....##
            ####..G
            """,
            7.0,
        ),
    ],
)
def test_hand_drawn_costs(text, expected_cells):
    traversable, marks = traversable_of(text), markers_of(text)
    costs = path_costs(traversable, marks["S"], RES)
    assert costs[marks["S"]] == 0.0
    assert costs[marks["G"]] == pytest.approx(expected_cells * RES)
    path = astar_path(traversable, marks["S"], marks["G"], RES)
    if math.isinf(expected_cells):
        assert path.shape == (0, 2)
    else:
        assert_valid_path(traversable, path, marks["S"], marks["G"])
        assert path_length_m(path, RES) == costs[marks["G"]]


def test_walls_and_unreachable_cells_are_inf():
    text = """
        S.#.
        ..#.
        ###G
        """
    traversable, marks = traversable_of(text), markers_of(text)
    costs = path_costs(traversable, marks["S"], RES)
    assert np.isinf(costs[~traversable]).all()
    assert np.isinf(costs[:, 3]).all()  # the right column is walled off
    assert np.isfinite(costs[1:, :2]).all()


def test_start_not_traversable_gives_inf_everywhere():
    traversable = traversable_of("#..\n...")
    start = (1, 0)  # the '#'
    assert np.isinf(path_costs(traversable, start, RES)).all()
    assert astar_path(traversable, start, (0, 2), RES).shape == (0, 2)
    assert astar_path(traversable, (0, 2), start, RES).shape == (0, 2)


def test_start_equals_goal():
    path = astar_path(np.ones((3, 3), dtype=bool), (1, 1), (1, 1), RES)
    assert path.tolist() == [[1, 1]]
    assert path_length_m(path, RES) == 0.0


def test_cells_outside_the_grid_are_rejected():
    traversable = np.ones((3, 4), dtype=bool)
    with pytest.raises(ValueError, match="outside"):
        path_costs(traversable, (3, 0), RES)
    with pytest.raises(ValueError, match="outside"):
        astar_path(traversable, (0, 0), (0, -1), RES)
    with pytest.raises(ValueError, match="resolution"):
        path_costs(traversable, (0, 0), 0.0)


def test_open_grid_costs_are_octile_distances():
    costs = path_costs(np.ones((9, 12), dtype=bool), (4, 2), RES)
    rows, cols = np.indices((9, 12))
    dr, dc = np.abs(rows - 4), np.abs(cols - 2)
    octile = np.maximum(dr, dc) - np.minimum(dr, dc) + SQRT2 * np.minimum(dr, dc)
    np.testing.assert_allclose(costs, octile * RES, rtol=1e-12)


def test_path_length_of_unit_and_longer_steps():
    assert path_length_m(np.array([[0, 0], [0, 1], [1, 2], [1, 2]]), 0.5) == (1 + SQRT2) * 0.5
    assert path_length_m(np.array([[0, 0], [3, 4]]), 0.1) == pytest.approx(0.5)
    assert path_length_m(np.empty((0, 2), dtype=np.int64), 0.1) == 0.0


# --- traversable_mask ---


def expected_mask(text: str) -> np.ndarray:
    return picture(text) == "o"


OBSTACLE_7x7 = """
    .......
    .......
    .......
    ...#...
    .......
    .......
    .......
    """


@pytest.mark.parametrize(
    ("radius_cells", "expected"),
    [
        # Radius 1: the border ring is 1 from outside the grid, the obstacle's
        # 4-neighbours are 1 from it; its diagonal neighbours, sqrt(2), stay.
        (
            1.0,
            """
            xxxxxxx
            xooooox
            xooxoox
            xoxxxox
            xooxoox
            xooooox
            xxxxxxx
            """,
        ),
        (
            1.5,
            """
            xxxxxxx
            xooooox
            xoxxxox
            xoxxxox
            xoxxxox
            xooooox
            xxxxxxx
            """,
        ),
        (
            0.0,
            """
            ooooooo
            ooooooo
            ooooooo
            oooxooo
            ooooooo
            ooooooo
            ooooooo
            """,
        ),
    ],
)
def test_traversable_mask_hand_drawn(radius_cells, expected):
    mask = traversable_mask(collapsed_of(OBSTACLE_7x7), radius_cells)
    assert mask.dtype == np.bool_
    np.testing.assert_array_equal(mask, expected_mask(expected))


def test_unknown_cells_block_like_occupied_ones():
    with_unknown = collapsed_of(
        """
        ?....
        .....
        .....
        """
    )
    all_free = collapsed_of("\n".join(["....."] * 3))
    np.testing.assert_array_equal(
        traversable_mask(with_unknown, 0.0),
        expected_mask(
            """
            xoooo
            ooooo
            ooooo
            """
        ),
    )
    # The middle row is 2 from outside the grid; (1, 1) is sqrt(2) from the '?'.
    np.testing.assert_array_equal(
        traversable_mask(with_unknown, 1.5),
        expected_mask(
            """
            xxxxx
            xxoox
            xxxxx
            """
        ),
    )
    np.testing.assert_array_equal(
        traversable_mask(all_free, 1.5),
        expected_mask(
            """
            xxxxx
            xooox
            xxxxx
            """
        ),
    )


@settings(deadline=None, max_examples=200)
@given(
    st.tuples(st.integers(1, 8), st.integers(1, 8)).flatmap(
        lambda shape: arrays(np.int8, shape, elements=st.sampled_from([-1, 0, 0, 0, 1]))
    ),
    st.sampled_from([0.0, 0.5, 1.0, 1.2, SQRT2, 2.0, 2.3]),
)
def test_traversable_mask_equals_brute_force(collapsed, radius_cells):
    rows, cols = collapsed.shape
    blocked = {(r, c) for r, c in np.argwhere(collapsed != FREE)}
    blocked |= {(r, c) for r in range(-1, rows + 1) for c in (-1, cols)}
    blocked |= {(r, c) for r in (-1, rows) for c in range(-1, cols + 1)}
    expected = np.zeros(collapsed.shape, dtype=bool)
    for r, c in np.argwhere(collapsed == FREE):
        expected[r, c] = all(math.hypot(r - br, c - bc) > radius_cells for br, bc in blocked)
    np.testing.assert_array_equal(traversable_mask(collapsed, radius_cells), expected)


@settings(deadline=None, max_examples=100)
@given(
    st.tuples(st.integers(1, 40), st.integers(1, 40)).flatmap(
        lambda shape: arrays(np.int8, shape, elements=st.sampled_from([-1, 0, 0, 0, 0, 0, 0, 1]))
    ),
    st.sampled_from([3.0, 3.5, 4.0, 4.5, 6.3, 9.0, 50.0, math.inf]),
)
def test_traversable_mask_equals_the_distance_transform_at_robot_radii(collapsed, radius_cells):
    """Radii of a real robot (0.2 m is 4 cells) on grids too big for the brute force: the
    exact distance transform of the non-free cells and the ring outside is the oracle."""
    blocked = np.ones((collapsed.shape[0] + 2, collapsed.shape[1] + 2), dtype=bool)
    blocked[1:-1, 1:-1] = collapsed != FREE
    expected = squared_distance_to_mask(blocked)[1:-1, 1:-1] > radius_cells**2
    np.testing.assert_array_equal(traversable_mask(collapsed, radius_cells), expected)


# --- nearest_traversable and candidate_cells ---


def test_nearest_traversable_returns_the_cell_itself_when_traversable():
    traversable = np.ones((3, 3), dtype=bool)
    assert nearest_traversable(traversable, (2, 1), 0.0) == (2, 1)


def test_nearest_traversable_breaks_ties_by_row_then_col():
    traversable = traversable_of(
        """
        #.#
        .#.
        #.#
        """
    )
    # All four traversable cells are 1 from the centre; (0, 1) is the smallest.
    assert nearest_traversable(traversable, (1, 1), 1.0) == (0, 1)
    assert nearest_traversable(traversable, (1, 1), 0.99) is None
    # A centroid between cells: (0.5, 1.0) is 0.5 from (0, 1).
    assert nearest_traversable(traversable, (0.5, 1.0), 5.0) == (0, 1)


def test_nearest_traversable_from_outside_the_grid():
    traversable = np.zeros((4, 4), dtype=bool)
    traversable[3, 3] = True
    assert nearest_traversable(traversable, (5, 5), 3.0) == (3, 3)
    assert nearest_traversable(traversable, (5, 5), 2.0) is None
    assert nearest_traversable(traversable, (-20, -20), 3.0) is None


@settings(deadline=None, max_examples=200)
@given(
    arrays(np.bool_, (6, 7)),
    st.tuples(st.floats(-2, 8, allow_nan=False), st.floats(-2, 9, allow_nan=False)),
    st.floats(0, 6),
)
def test_nearest_traversable_equals_brute_force(traversable, cell, radius):
    options = [
        ((r - cell[0]) ** 2 + (c - cell[1]) ** 2, int(r), int(c))
        for r, c in np.argwhere(traversable)
        if (r - cell[0]) ** 2 + (c - cell[1]) ** 2 <= radius * radius
    ]
    expected = min(options)[1:] if options else None
    assert nearest_traversable(traversable, cell, radius) == expected


@settings(deadline=None, max_examples=200)
@given(
    arrays(np.bool_, (6, 7)),
    arrays(np.bool_, (6, 7)),
    st.lists(
        st.tuples(st.floats(-2, 8, allow_nan=False), st.floats(-2, 9, allow_nan=False)),
        max_size=5,
    ),
    st.floats(0, 6),
)
def test_nearest_reachable_each_equals_brute_force(traversable, unreached, centres, radius):
    costs = np.where(unreached, np.inf, 1.0)
    found = nearest_reachable_each(traversable, costs, np.array(centres), radius)
    assert found.shape == (len(centres), 2)
    for (cr, cc), got in zip(centres, found, strict=True):
        options = [
            ((r - cr) ** 2 + (c - cc) ** 2, int(r), int(c))
            for r, c in np.argwhere(traversable & ~unreached)
            if (r - cr) ** 2 + (c - cc) ** 2 <= radius * radius
        ]
        expected = min(options)[1:] if options else (-1, -1)
        assert tuple(got) == expected


def test_candidate_cells_on_a_stride():
    traversable = traversable_of(
        """
        .....
        ..#..
        .....
        #....
        """
    )
    got = candidate_cells(traversable, 2)
    assert got.dtype == np.int64
    # Rows 0 and 2, cols 0, 2, 4; (0, 0) and (2, 2) are walls.
    assert got.tolist() == [[0, 2], [0, 4], [2, 0], [2, 4]]
    assert candidate_cells(traversable, 1).tolist() == np.argwhere(traversable).tolist()
    with pytest.raises(ValueError, match="stride"):
        candidate_cells(traversable, 0)
    assert candidate_cells(np.zeros((3, 3), dtype=bool), 1).shape == (0, 2)


def skeleton_oracle(traversable: np.ndarray, stride: int) -> list[list[int]]:
    """skeleton_cells by its definition, cell by cell: clearance to every untraversable cell
    (a ring outside the grid included), the ridge along four lines, the best cell per block."""
    rows, cols = traversable.shape
    blocked = [(r, c) for r in range(-1, rows + 1) for c in range(-1, cols + 1)
               if not (0 <= r < rows and 0 <= c < cols and traversable[r, c])]  # fmt: skip

    def clearance(r, c):
        if not (0 <= r < rows and 0 <= c < cols and traversable[r, c]):
            return 0
        return min((r - br) ** 2 + (c - bc) ** 2 for br, bc in blocked)

    best = {}
    for r, c in itertools.product(range(rows), range(cols)):
        if not traversable[r, c]:
            continue
        d = clearance(r, c)
        on_ridge = False
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a, b = clearance(r - dr, c - dc), clearance(r + dr, c + dc)
            on_ridge |= d >= a and d >= b and (d > a or d > b)
        key = (r // stride, c // stride)
        if on_ridge and (key not in best or d > best[key][0]):
            best[key] = (d, [r, c])
    return [best[key][1] for key in sorted(best)]


@settings(max_examples=150, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))), st.integers(1, 4))
def test_skeleton_cells_against_the_definition(traversable, stride):
    got = skeleton_cells(traversable, stride)
    assert got.dtype == np.int64 and got.shape[1:] == (2,)
    assert got.tolist() == skeleton_oracle(traversable, stride)


def test_a_corridors_skeleton_is_its_centre_line():
    traversable = traversable_of(
        """
        ...............
        ...............
        ...............
        ...............
        ...............
        """
    )
    got = skeleton_cells(traversable, 3)
    # Row 2 is the centre; the ends' blocks add the corners' diagonals (rows 1 and 3 within
    # three columns of an end), never the rows along the walls.
    assert {r for r, c in got if 3 <= c <= 11} == {2}
    assert all(1 <= r <= 3 for r, _ in got)
    with pytest.raises(ValueError, match="stride"):
        skeleton_cells(traversable, 0)
    assert skeleton_cells(np.zeros((3, 3), dtype=bool), 2).shape == (0, 2)
