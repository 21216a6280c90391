"""The live image-quality map (server/missions/quality_map.py) on hand-drawn grids and on a
map known perfectly, where it must be exactly the paper's ground-truth metric."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.evaluation.metric import segment_pixels, wall_segments
from server.evaluation.visibility import reachable_free
from server.explore.geometry import GridGeometry
from server.explore.grid import AngleGrid
from server.missions.quality_map import _known_wall_pixels, compute_quality, quality_pixels
from server.worlds.world import load_world

G = GridGeometry(origin_x_m=0.0, origin_y_m=0.0, resolution_m=0.1, rows=6, cols=8)
KNOWN = 3.0  # log-odds well past the 0.65 / 0.35 thresholds


def grid_from(
    picture: str, seen: dict[tuple[int, int], str] | None = None, res: float = 0.1
) -> AngleGrid:
    """A 4-layer grid from an ASCII picture (top row first): '#' wall, '.' free, '?' unknown.
    seen: (row, col) -> the sides ("ENWS") a wall was seen from (default: all four)."""
    lines = picture.strip().splitlines()
    grid = AngleGrid(GridGeometry(0.0, 0.0, res, len(lines), len(lines[0])), 4)
    for r_top, line in enumerate(lines):
        r = len(lines) - 1 - r_top
        for c, ch in enumerate(line):
            if ch == ".":
                grid.log_odds[:, r, c] = -KNOWN
            elif ch == "#":
                sides = (seen or {}).get((r, c), "ENWS")
                for k, side in enumerate("ENWS"):
                    grid.log_odds[k, r, c] = KNOWN if side in sides else -KNOWN
    return grid


def test_a_wall_seen_from_the_north_is_scored_by_its_angular_size():
    """One wall row 0, seen from the north by a capture 0.35 m above its middle.

    row 4  . . . . . . . .
    row 3  . . . . . . . .
    row 2  . . . . . . . .
    row 1  . . . . . . . .
    row 0  # # # # # # # #   seen from N only
    """
    picture = "\n".join(["........"] * 4 + ["########"])
    grid = grid_from(picture, {(0, c): "N" for c in range(8)})
    capture = (0.4, 0.45)
    q = compute_quality(7, grid, [capture], width_px=8229)
    # Only the north faces count: 8 cells = 0.8 m, cut in 10 cm segments.
    assert q.summary["segments"] == 8
    # Brute force: each segment's angle from the capture, times W / 2 pi.
    expected = []
    for c in range(8):
        a0 = math.atan2(0.1 - capture[1], c * 0.1 - capture[0])
        a1 = math.atan2(0.1 - capture[1], (c + 1) * 0.1 - capture[0])
        expected.append(abs(a1 - a0) * 8229 / (2 * math.pi))
    assert np.allclose(sorted(q.segment_px), sorted(expected))
    assert np.allclose(np.sort(q.cell_px[0]), np.sort(expected))
    assert np.isnan(q.cell_px[1:]).all()  # only wall cells carry a value
    low = sum(e < 20 for e in expected)
    assert q.summary["share_seen_under_threshold"] == round(low / 8, 4)


def test_the_shares_weigh_each_known_wall_piece_by_its_length():
    """A 15 cm run at 0.05 m is a 10 cm and a 5 cm piece: each counts by its length, so a
    short end piece under 20 px weighs half a full one (by count it weighed as much)."""
    picture = "\n".join(["........"] * 94 + [".###..##"])
    grid = grid_from(picture, {(0, c): "N" for c in (1, 2, 3, 6, 7)}, res=0.05)
    capture = np.array([[0.2, 4.5]])  # 4.45 m off: 10 cm spans about 29 px, 5 cm about 15
    q = compute_quality(3, grid, capture, width_px=8229)
    segments, pixels = _known_wall_pixels(grid, grid.collapsed(), capture, 8229)
    lengths = np.round(segments.length_m, 3)
    assert sorted(lengths) == [0.05, 0.1, 0.1]
    assert (pixels < 20).tolist() == (lengths == 0.05).tolist()  # only the short piece
    assert q.summary["share_seen_under_threshold"] == round(0.05 / 0.25, 4)  # 1/3 by count
    assert q.summary["share_all_unseen_or_under"] == 0.2
    assert q.summary["segments"] == 3


def test_faces_a_wall_was_not_seen_from_are_not_wall():
    """A step in a wall seen from the north only: its east face is no wall surface.

    row 2  . . . .
    row 1  # # . .     (1, 1) seen from N; its east face looks at (1, 2), but the
    row 0  # # # #     grid has no east evidence for it: a staircase artefact.
    """
    grid = grid_from(
        "....\n##..\n####", {(1, 0): "N", (1, 1): "N", **{(0, c): "N" for c in range(4)}}
    )
    faces = compute_quality(1, grid, [(0.35, 0.25)])
    assert faces.summary["segments"] == 4  # the four north faces, no east face
    seen_all = grid_from("....\n##..\n####")
    assert compute_quality(1, seen_all, [(0.35, 0.25)]).summary["segments"] == 5


def test_on_a_perfectly_known_map_it_is_the_ground_truth_metric():
    world = load_world("hallway")
    grid = AngleGrid(world.geometry, 4)
    grid.log_odds[:] = np.where(world.solid, KNOWN, -KNOWN)[None]
    captures = [world.starts[0], (world.starts[0][0] + 3.0, world.starts[0][1])]
    q = compute_quality(3, grid, captures)
    reachable = reachable_free(world.solid, world.geometry, world.starts[0])
    truth = segment_pixels(
        world.solid, world.geometry, wall_segments(world.solid, world.geometry, reachable),
        captures,
    )  # fmt: skip
    assert np.allclose(np.sort(q.segment_px), np.sort(truth))


def test_the_image_colours_walls_and_keeps_the_pixel_frame():
    grid = grid_from("....\n#..#\n####")
    q = compute_quality(1, grid, [(0.15, 0.15)], width_px=400)
    pixels = quality_pixels(q)
    assert pixels.shape == (3, 4, 3)
    colours = {tuple(p) for p in pixels.reshape(-1, 3)}
    assert colours & {(220, 40, 40), (40, 170, 70), (150, 150, 150)}


def test_a_one_layer_grid_is_refused():
    with pytest.raises(ValueError, match="4-layer"):
        compute_quality(1, AngleGrid(G, 1), [(0.1, 0.1)])
