"""The scene's layers and the console's images on tiny hand-drawn grids, with exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry
from server.explore.grid import AngleGrid
from server.missions import images
from server.viewer import layers

G = GridGeometry(origin_x_m=1.0, origin_y_m=2.0, resolution_m=0.1, rows=3, cols=4)


def test_angle_marks_paint_the_cell_in_front_of_each_seen_face():
    """Row 1, col 2 is a wall seen from the east and the north; row 0, col 0 from the south
    (its front cell would be off the map: no mark) and from the east.

    row 2  . . n .      n, e: the cells painted for W's north and east faces
    row 1  . . W e      W: seen E + N
    row 0  S e . .      S: seen S (off the map) + E
    """
    grid = AngleGrid(G, 4)
    grid.log_odds[0, 1, 2] = grid.log_odds[1, 1, 2] = 3.0  # E, N
    grid.log_odds[3, 0, 0] = grid.log_odds[0, 0, 0] = 3.0  # S, E
    grid.log_odds[2, 2, 3] = 0.2  # below the occupied threshold: not a wall, no mark
    rgba = layers.angle_marks_rgba(grid, k=4)
    assert rgba.shape == (12, 16, 4)
    e, n, w, s = (tuple(c) for c in layers.DIRECTION_COLORS)

    def block(row: int, col: int) -> set:
        """The colours of cell (row, col)'s 4 x 4 block (image row 0 is the top)."""
        top = (G.rows - 1 - row) * 4
        return {
            tuple(p[:3]) if p[3] else None
            for p in rgba[top : top + 4, col * 4 : col * 4 + 4].reshape(-1, 4)
        }

    assert block(1, 3) == {e} and block(2, 2) == {n} and block(0, 1) == {e}
    assert block(1, 2) == {None} and block(0, 0) == {None}  # the walls themselves stay dark
    assert (rgba[..., 3] > 0).sum() == 3 * 16
    assert w not in {tuple(p[:3]) for p in rgba.reshape(-1, 4) if p[3]}
    assert s not in {tuple(p[:3]) for p in rgba.reshape(-1, 4) if p[3]}


def test_quality_overlay_colours_walls_by_their_best_image():
    cell_px = np.full((3, 4), np.nan)
    cell_px[0, 0], cell_px[1, 1], cell_px[2, 3] = 0.0, 12.0, 35.0
    rgba = layers.quality_rgba(cell_px, 20.0, k=2)
    from server.missions.quality_map import GOOD_RGB, LOW_RGB, UNSEEN_RGB

    assert tuple(rgba[5, 0, :3]) == UNSEEN_RGB  # cell (0, 0): the bottom-left block
    assert tuple(rgba[2, 2, :3]) == LOW_RGB
    assert tuple(rgba[0, 7, :3]) == GOOD_RGB
    assert (rgba[..., 3] > 0).sum() == 3 * 4


def test_mark_resolution_shrinks_on_large_maps():
    assert layers.marks_pixels_per_cell(G) == 4
    big = GridGeometry(0.0, 0.0, 0.05, rows=945, cols=1165)
    assert layers.marks_pixels_per_cell(big) == 3  # 3495 px <= 4096


def test_angle_marks_refuse_a_one_layer_grid():
    with pytest.raises(ValueError, match="4-layer"):
        layers.angle_marks_rgba(AngleGrid(G, 1))


def test_candidate_status_tells_chosen_held_and_near_panorama_apart():
    decisions = [
        {"robot": "b", "goal": [3.0, 0.0], "candidates": []},
        {
            "robot": "a",
            "goal": [0.0, 0.0],
            "candidates": [
                {"x": 0.0, "y": 0.0, "reward": 50.0, "cost": 1.0, "ratio": 50.0},
                {"x": 3.5, "y": 0.0, "reward": 90.0, "cost": 4.0, "ratio": 22.5, "excluded": True},
                {"x": 1.0, "y": 1.0, "reward": 20.0, "cost": 2.0, "ratio": 10.0, "excluded": True},
                {"x": 2.0, "y": 0.0, "reward": 10.0, "cost": 2.0, "ratio": 5.0},
            ],
        },
    ]
    marks = layers.candidate_marks(decisions, exclusion_radius_m=1.0)
    assert [i["status"] for i in marks.info] == ["chosen", "held", "near panorama", "candidate"]
    assert marks.positions.shape == (4, 3)
    assert marks.scales[0] > marks.scales[1] > marks.scales[3]
    assert [i["robot"] for i in marks.info] == ["a"] * 4  # b's latest decision has none


def test_robot_paths_keep_only_corners_in_robot_colours():
    """A grid path east, east, north-east, north: three straight runs, three segments."""
    path = [[0, 0], [0.05, 0], [0.1, 0], [0.15, 0.05], [0.15, 0.1], [0.15, 0.15]]
    decisions = [{"robot": "b", "path": path}, {"robot": "a", "path": []}]
    segments, colors = layers.robot_paths(decisions, {"a": 0, "b": 1})
    assert segments[:, :, :2] == pytest.approx(
        np.array(
            [[[0, 0], [0.1, 0]], [[0.1, 0], [0.15, 0.05]], [[0.15, 0.05], [0.15, 0.15]]],
            dtype=np.float32,
        )
    )
    back = layers.corners(np.array([[0, 0], [1, 0], [0, 0]], dtype=float))
    assert len(back) == 3  # a reversal is a corner too
    assert (colors == layers.robot_color(1)).all()


def test_yaw_quaternions_rotate_about_z():
    q = layers.yaw_wxyz([0.0, math.pi / 2, math.pi])
    assert q == pytest.approx(np.array([[1, 0, 0, 0], [0.7071068, 0, 0, 0.7071068], [0, 0, 0, 1]]))


def test_meshes_index_their_own_vertices():
    for vertices, faces in (layers.cylinder_mesh(0.1, 0.5, 6), layers.arrow_mesh()):
        assert faces.min() == 0 and faces.max() == len(vertices) - 1
        assert len(np.unique(faces)) == len(vertices)


def test_image_rows_run_top_down_and_blocks_keep_walls():
    cells = np.arange(12).reshape(3, 4)
    assert images.image_from_cells(cells, 1, -1, np.max).tolist() == cells[::-1].tolist()
    solid = np.zeros((3, 4), dtype=bool)
    solid[0, 3] = True  # bottom-right cell
    # k = 2: image of 2 x 2 pixels, padded at the top; the wall's block is bottom-right.
    assert images.image_from_cells(solid, 2, False, np.max).tolist() == [
        [False, False],
        [False, True],
    ]
    assert images.image_from_cells(cells, 2, -1, images.first_of_block).tolist() == [
        [8, 10],
        [0, 2],
    ]


def test_downscale_factor_keeps_the_longest_side_within_the_limit():
    big = GridGeometry(0.0, 0.0, 0.05, rows=100, cols=4097)
    assert images.downscale_factor(big) == 3 and images.pixel_metres(big) == pytest.approx(0.15)
    assert images.downscale_factor(G) == 1


def test_reward_cells_paint_only_free_cells_of_each_candidates_block():
    """Candidates at (1, 1) and (1, 3) with stride 2: blocks rows 0-1, cols 0-1 and 2-3.

    row 2  F F F F
    row 1  F F F #
    row 0  F ? F F
    """
    states = np.full((3, 4), FREE, dtype=np.int8)
    states[1, 3], states[0, 1] = OCCUPIED, UNKNOWN
    cells = np.array([[1, 1], [1, 3]])
    rgb = images.reward_cells_rgb(states, cells, np.array([0.0, 8.0]), stride=2, vmax=8.0)
    grey = (rgb[..., 0] == rgb[..., 1]) & (rgb[..., 1] == rgb[..., 2])
    assert grey.tolist() == [
        [False, True, False, False],
        [False, False, False, True],
        [True, True, True, True],
    ]
    assert tuple(rgb[1, 3]) == (images.OCCUPIED_GREY,) * 3
    assert tuple(rgb[0, 1]) == (images.UNKNOWN_GREY,) * 3
    assert rgb[0, 2, 0] > rgb[0, 2, 2] and rgb[0, 0, 2] > rgb[0, 0, 0]  # red high, blue low


def test_paths_overlay_draws_each_path_in_its_robot_colour_on_the_map_frame():
    """A path along row 1's centre line (y = 2.15) from col 0 to col 3, at 4 px per cell."""
    decisions = [{"robot": "b", "path": [[1.05, 2.15], [1.2, 2.15], [1.35, 2.15]]}]
    rgba = layers.paths_rgba(decisions, {"b": 1}, G, k=4)
    assert rgba.shape == (12, 16, 4)
    drawn = rgba[..., 3] > 0
    rows = np.flatnonzero(drawn.any(axis=1))
    assert rows.min() >= 4 and rows.max() <= 7 and len(rows) == 3  # grid row 1: rows 4-7
    assert drawn[:, 2:13].any(axis=0).all() and not drawn[:, :1].any()
    assert {tuple(p[:3]) for p in rgba[drawn]} == {tuple(layers.robot_color(1))}
