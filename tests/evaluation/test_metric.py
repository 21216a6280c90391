"""The wall-segment metric (SPEC 1.6) on tiny hand-drawn grids with hand-computed answers.

The box room used throughout, res 0.1 m, 20 x 20 cells, a one-cell solid border:

    y=2.0 ####################
          #..................#   top wall face at y = 1.9, normal -y
          #..................#
          ...
    y=0.0 ####################
         x=0                 x=2.0
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.evaluation.metric import quality_summary, segment_pixels, wall_segments
from server.evaluation.visibility import reachable_free, reachable_from_any
from server.explore.geometry import GridGeometry

W = 8229
PX_PER_RAD = W / (2 * math.pi)


def box(rows: int = 20, cols: int = 20, res: float = 0.1):
    solid = np.zeros((rows, cols), dtype=bool)
    solid[0, :] = solid[-1, :] = solid[:, 0] = solid[:, -1] = True
    return solid, GridGeometry(0.0, 0.0, res, rows, cols)


def score(solid, geometry, captures, start=(0.55, 0.55), **kwargs):
    segments = wall_segments(solid, geometry, reachable_free(solid, geometry, start))
    return segments, segment_pixels(solid, geometry, segments, captures, width_px=W, **kwargs)


def index_at(segments, x: float, y: float, normal=None) -> int:
    """The segment whose centre is (x, y) (and whose normal matches, when given)."""
    hit = np.hypot(*(segments.centre - (x, y)).T) < 1e-6
    if normal is not None:
        hit &= np.all(np.isclose(segments.normal, normal), axis=1)
    (found,) = np.flatnonzero(hit)
    return int(found)


def test_head_on_wall_at_known_distance():
    solid, g = box()
    d = 1.0  # capture at y = 0.9, top wall face at y = 1.9
    segments, px = score(solid, g, [(0.95, 0.9)])
    front = px[index_at(segments, 0.95, 1.9)]
    assert front == pytest.approx(2 * math.atan(0.05 / d) * PX_PER_RAD, abs=1e-6)
    # Farther along the wall: the difference of the end points' angles.
    for k in range(1, 6):
        u0, u1 = 0.05 + 0.1 * (k - 1), 0.05 + 0.1 * k
        expected = (math.atan(u1 / d) - math.atan(u0 / d)) * PX_PER_RAD
        assert px[index_at(segments, 0.95 + 0.1 * k, 1.9)] == pytest.approx(expected, abs=1e-6)
        assert px[index_at(segments, 0.95 - 0.1 * k, 1.9)] == pytest.approx(expected, abs=1e-6)


def test_occluded_segment_is_unseen_and_its_neighbours_are_seen():
    """A pillar cell (x 0.9-1.0, y 1.0-1.1) shadows the top wall from x 0.818 to 1.082."""
    solid, g = box()
    solid[10, 9] = True
    capture = (0.95, 0.45)
    segments, px = score(solid, g, [capture])
    for x in (0.85, 0.95, 1.05):
        assert px[index_at(segments, x, 1.9)] == 0.0
    d = 1.9 - capture[1]
    for x in (0.75, 1.15):
        u0, u1 = abs(x - 0.95) - 0.05, abs(x - 0.95) + 0.05
        expected = (math.atan(u1 / d) - math.atan(u0 / d)) * PX_PER_RAD
        assert px[index_at(segments, x, 1.9)] == pytest.approx(expected, abs=1e-6)
    # The pillar's own near face is seen head-on from 0.55 m.
    near = px[index_at(segments, 0.95, 1.0, normal=(0, -1))]
    assert near == pytest.approx(2 * math.atan(0.05 / 0.55) * PX_PER_RAD, abs=1e-6)


def test_grazing_angle_gives_the_small_extent():
    solid, g = box()
    sx, sy = 0.15, 1.85  # 5 cm below the top wall's face, near its left end
    segments, px = score(solid, g, [(sx, sy)])
    i = index_at(segments, 1.55, 1.9)
    a0 = math.atan2(1.9 - sy, 1.5 - sx)
    a1 = math.atan2(1.9 - sy, 1.6 - sx)
    expected = (a0 - a1) * PX_PER_RAD
    assert px[i] == pytest.approx(expected, abs=1e-6)
    assert 3.0 < px[i] < 3.6  # far below the 20 px threshold


def test_score_is_the_maximum_over_captures():
    solid, g = box()
    near, far = (0.95, 1.4), (0.95, 0.4)
    segments, both = score(solid, g, [far, near])
    _, only_near = score(solid, g, [near])
    _, only_far = score(solid, g, [far])
    np.testing.assert_array_equal(both, np.maximum(only_near, only_far))
    i = index_at(segments, 0.95, 1.9)
    assert both[i] == pytest.approx(2 * math.atan(0.05 / 0.5) * PX_PER_RAD, abs=1e-6)


def test_max_range_excludes_far_captures():
    solid, g = box()
    segments, unlimited = score(solid, g, [(0.95, 0.4)])
    i = index_at(segments, 0.95, 1.9)  # 1.5 m away
    _, short = score(solid, g, [(0.95, 0.4)], max_range_m=1.0)
    _, long = score(solid, g, [(0.95, 0.4)], max_range_m=2.0)
    assert unlimited[i] > 0 and short[i] == 0.0 and long[i] == unlimited[i]
    bottom = index_at(segments, 0.95, 0.1)  # 0.3 m away: still seen
    assert short[bottom] == unlimited[bottom] > 0


def test_back_faces_are_never_seen():
    """A one-cell wall across the room's middle (row 10, cols 5-14): only its near face is seen."""
    solid, g = box()
    solid[10, 5:15] = True
    segments, px = score(solid, g, [(0.95, 0.5)])
    assert px[index_at(segments, 0.95, 1.0, normal=(0, -1))] > 0
    assert px[index_at(segments, 0.95, 1.1, normal=(0, 1))] == 0.0
    far_side = np.isclose(segments.centre[:, 1], 1.1) & (segments.normal[:, 1] > 0)
    assert far_side.sum() == 10 and np.all(px[far_side] == 0)


def test_wall_segments_cover_the_reachable_perimeter_in_10cm_pieces():
    # res 0.05: interior 0.5 m x 0.3 m -> 5 + 5 + 3 + 3 segments.
    solid, g = box(rows=8, cols=12, res=0.05)
    segments = wall_segments(solid, g, reachable_free(solid, g, (0.2, 0.2)))
    assert len(segments) == 16
    np.testing.assert_allclose(segments.length_m, 0.1)
    assert segments.length_m.sum() == pytest.approx(2 * (0.5 + 0.3))
    # Normals point into the room.
    towards_centre = (0.3, 0.2) - segments.centre
    assert np.all(np.sum(towards_centre * segments.normal, axis=1) > 0)


def test_a_short_last_piece_is_kept_when_at_least_half_a_segment():
    # Interior 0.35 m x 0.1 m at res 0.05: the long sides are 0.1, 0.1, 0.1, 0.05.
    solid, g = box(rows=4, cols=9, res=0.05)
    segments = wall_segments(solid, g, reachable_free(solid, g, (0.1, 0.1)))
    assert len(segments) == 4 + 4 + 1 + 1
    assert segments.length_m.sum() == pytest.approx(2 * (0.35 + 0.1))


@pytest.mark.parametrize("res", [0.04, 0.025, 0.03, 0.07])
def test_no_wall_is_left_out_at_a_resolution_that_does_not_divide_5cm(res):
    """One-cell steps and runs with a short remainder: every face's length is in some
    segment, and every segment is 5-15 cm, or the whole run when that is shorter."""
    solid, g = box(rows=30, cols=30, res=res)
    for k in range(3, 27, 2):  # a staircase wall: one-cell runs along both axes
        solid[k : k + 2, k] = True
    solid[20, 3:10] = True  # 7 cells: a run of 7 res
    reachable = reachable_free(solid, g, (2 * res + res / 2, g.rows * res - 2.5 * res))
    segments = wall_segments(solid, g, reachable)
    # The faces between reachable free cells and solid ones, counted cell by cell.
    faces = 0
    free = reachable
    faces += np.count_nonzero(free[:-1, :] & solid[1:, :]) + np.count_nonzero(
        free[1:, :] & solid[:-1, :]
    )
    faces += np.count_nonzero(free[:, :-1] & solid[:, 1:]) + np.count_nonzero(
        free[:, 1:] & solid[:, :-1]
    )
    assert segments.length_m.sum() == pytest.approx(faces * res)
    short = segments.length_m < 0.05 - 1e-9
    assert np.all(segments.length_m < 0.15 + 1e-9)
    # A piece under 5 cm is a whole run: a one-cell step at these resolutions.
    np.testing.assert_allclose(segments.length_m[short], res)
    assert short.any() == (res < 0.05)


def test_only_faces_next_to_reachable_free_cells_count():
    """A closed 4 x 4 ring (cols 8-11, rows 8-11) with a 2 x 2 free pocket inside."""
    solid, g = box()
    solid[8:12, 8:12] = True
    solid[9:11, 9:11] = False
    reachable = reachable_free(solid, g, (0.35, 0.35))
    assert not reachable[9:11, 9:11].any()
    segments = wall_segments(solid, g, reachable)
    # Room 1.8 x 4 sides, the ring's outside 0.4 x 4 sides; none of the pocket's 0.2 x 4.
    assert len(segments) == 72 + 16
    assert segments.length_m.sum() == pytest.approx(4 * 1.8 + 4 * 0.4)
    inside = (segments.centre > 0.9) & (segments.centre < 1.1)
    assert not np.any(inside.all(axis=1))


def test_quality_summary_shares():
    pixels = np.array([0, 0, 5, 19.9, 20, 25, 100, 300.0])
    summary = quality_summary(pixels, threshold_px=20)
    assert summary["segments"] == 8
    assert summary["segments_seen"] == 6
    assert summary["share_seen_under_threshold"] == pytest.approx(round(2 / 6, 4))
    assert summary["share_all_unseen_or_under"] == 0.5
    assert summary["median_px_seen"] == pytest.approx(22.5)
    assert sum(summary["histogram_counts"]) == 6
    assert summary["histogram_counts"][:5] == [0, 1, 0, 1, 2]


def test_quality_summary_with_nothing_seen():
    summary = quality_summary(np.zeros(4))
    assert summary["share_seen_under_threshold"] is None
    assert summary["share_all_unseen_or_under"] == 1.0


def _lab_walls_and_points(seed: int, count: int):
    """The lab, its reachable walls' segments, and `count` random reachable free points
    ((count, 2) metres) drawn with the seed."""
    from server.worlds.world import load_world

    world = load_world("lab")
    reachable = reachable_free(world.solid, world.geometry, world.starts[0])
    segments = wall_segments(world.solid, world.geometry, reachable)
    free = np.argwhere(reachable)
    cells = free[np.random.default_rng(seed).choice(len(free), count, replace=False)]
    points = np.stack(world.geometry.world_from_cell(cells[:, 0], cells[:, 1]), axis=1)
    return world, segments, points


def test_the_quality_curve_equals_scoring_every_prefix_of_the_captures():
    """Entry k of the curve is the summary of the first k captures, scored from scratch."""
    from server.evaluation.metric import quality_curve

    world, segments, captures = _lab_walls_and_points(seed=4, count=9)
    curve = quality_curve(world.solid, world.geometry, segments, captures, width_px=W)
    assert curve["all"][0] == 1.0 and math.isnan(curve["seen"][0])
    for k in range(1, len(captures) + 1):
        pixels = segment_pixels(world.solid, world.geometry, segments, captures[:k], width_px=W)
        summary = quality_summary(pixels)
        assert curve["all"][k] == pytest.approx(summary["share_all_unseen_or_under"], abs=5e-5)
        assert curve["seen"][k] == pytest.approx(summary["share_seen_under_threshold"], abs=5e-5)
    assert np.all(np.diff(curve["all"]) <= 0), "more captures never leave more blind spots"


def test_segments_reaching_counts_what_each_capture_alone_images_at_the_bar():
    """segments_reaching equals scoring every point alone with segment_pixels and counting
    the segments at the threshold or more (its range cut-off drops none that reach it)."""
    from server.evaluation.metric import segments_reaching

    world, segments, points = _lab_walls_and_points(seed=5, count=15)
    for threshold in (5.0, 20.0, 60.0):
        expected = [
            np.count_nonzero(
                segment_pixels(world.solid, world.geometry, segments, [p]) >= threshold
            )
            for p in points
        ]
        counts = segments_reaching(world.solid, world.geometry, segments, points, threshold)
        assert counts.tolist() == expected
    assert len(set(expected)) > 3  # the points differ, so a wrong count would show


def test_reachable_from_any_is_the_union_over_its_points():
    """Two rooms split by a wall: each point adds its own room; a wall, an outside point or a
    second point in a room add nothing."""
    solid = np.zeros((10, 20), dtype=bool)
    solid[[0, -1], :] = solid[:, [0, -1]] = True
    solid[:, 10] = True
    g = GridGeometry(0.0, 0.0, 0.1, 10, 20)
    points = [(0.25, 0.25), (0.35, 0.45), (1.55, 0.55), (1.05, 0.5), (-3.0, 0.0)]
    union = np.zeros(g.shape, dtype=bool)
    for p in points:
        union |= reachable_free(solid, g, p)
    assert np.array_equal(reachable_from_any(solid, g, points), union)
    assert union[2, 2] and union[5, 15] and not union[5, 10]
    assert not reachable_from_any(solid, g, []).any()
