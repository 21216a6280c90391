"""The angle grid: layer bins, scan insertion rules, clamping and the collapsed view."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry
from server.explore.grid import (
    HIT_NUDGE_CELLS,
    AngleGrid,
    LogOddsModel,
    PanoramaSensor,
    incidence_layer,
    layer_from_direction,
    logistic,
)
from server.explore.raycast import segment_cells

FREE_LO = np.float32(-0.4)
OCC_LO = np.float32(0.85)
E, N, W, S = 0, 1, 2, 3


# --- layer bins ---------------------------------------------------------------------------


@settings(deadline=None, max_examples=300)
@given(
    st.integers(0, 3),
    st.floats(-math.pi / 4 + 1e-9, math.pi / 4 - 1e-9),
    st.integers(-3, 3),
)
def test_layer_k_covers_k_half_pi_plus_minus_quarter_pi(k, offset, turns):
    angle = k * math.pi / 2 + offset + 2 * math.pi * turns
    assert layer_from_direction(angle, 4) == k


def test_bins_are_closed_below_and_open_above():
    assert layer_from_direction(-math.pi / 4, 4) == E
    assert layer_from_direction(math.pi / 4, 4) == N
    assert layer_from_direction(3 * math.pi / 4, 4) == W
    assert layer_from_direction(5 * math.pi / 4, 4) == S
    np.testing.assert_array_equal(layer_from_direction(np.linspace(-7, 7, 50), 1), 0)


def test_incidence_layer_is_the_direction_the_cell_is_seen_from():
    # A beam going +x hits a wall that is seen from the West, and so on round the compass.
    beams = np.array([0.0, math.pi / 2, math.pi, 3 * math.pi / 2, -math.pi / 2])
    np.testing.assert_array_equal(incidence_layer(beams, 4), [W, S, E, N, N])
    np.testing.assert_array_equal(incidence_layer(beams, 1), 0)
    # Head-on views of axis-aligned walls sit mid-bin: a small yaw error keeps the layer.
    np.testing.assert_array_equal(incidence_layer(beams + 0.3, 4), [W, S, E, N, N])
    np.testing.assert_array_equal(incidence_layer(beams - 0.3, 4), [W, S, E, N, N])


# --- scan insertion on a hand-drawn box -----------------------------------------------------

UNIT = GridGeometry(0.0, 0.0, 1.0, rows=6, cols=8)
ROBOT = (2.5, 2.5)  # cell (2, 2)
CROSS_ANGLES = np.array([0.0, math.pi / 2, math.pi, 3 * math.pi / 2])
CROSS_RANGES = np.array([3.6, 2.6, 1.6, 1.6])


def expected_cross(layers: int) -> np.ndarray:
    """Log-odds after the four-beam scan from R into the box (res 1 m, z_max 10 m).

    row 5  . . O . . . . .     O: the hit cell, occupied only in its incidence layer
    row 4  . . F . . . . .     F: free in every layer
    row 3  . . F . . . . .
    row 2  O F R F F F O .     R: the robot's cell (free)
    row 1  . . F . . . . .
    row 0  . . O . . . . .
           0 1 2 3 4 5 6 7
    """
    lo = np.zeros((layers, 6, 8), dtype=np.float32)
    for r, c in [(2, 2), (2, 3), (2, 4), (2, 5), (3, 2), (4, 2), (2, 1), (1, 2)]:
        lo[:, r, c] = FREE_LO
    seen_from = {(2, 6): W, (5, 2): S, (2, 0): E, (0, 2): N}
    for (r, c), layer in seen_from.items():
        lo[layer % layers, r, c] = OCC_LO
    return lo


@pytest.mark.parametrize("layers", [4, 1])
def test_hand_made_scan_frees_all_layers_and_occupies_the_incidence_layer(layers):
    grid = AngleGrid(UNIT, layers=layers)
    update = grid.insert_scan(*ROBOT, CROSS_ANGLES, CROSS_RANGES, z_max_m=10.0)
    np.testing.assert_array_equal(grid.log_odds, expected_cross(layers))
    np.testing.assert_array_equal(update.changed_mask(), np.any(grid.log_odds != 0, axis=0))


@pytest.mark.parametrize("order", [[0, 1], [1, 0]])
def test_occupied_beats_free_within_one_scan(order):
    # Beam 0 ends in cell (2, 4); beam 1 runs on through it. Order must not matter.
    angles = np.array([0.0, 0.0])[order]
    ranges = np.array([2.1, 4.1])[order]
    grid = AngleGrid(UNIT)
    grid.insert_scan(*ROBOT, angles, ranges, z_max_m=10.0)
    np.testing.assert_array_equal(grid.log_odds[:, 2, 4], [FREE_LO, FREE_LO, OCC_LO, FREE_LO])
    np.testing.assert_array_equal(grid.log_odds[:, 2, 6], [0, 0, OCC_LO, 0])


def test_each_cell_is_updated_once_per_layer_per_scan():
    angles = 2 * math.pi * np.arange(360) / 360
    grid = AngleGrid(UNIT)
    update = grid.insert_scan(*ROBOT, angles, np.full(360, 1.7), z_max_m=10.0)
    np.testing.assert_array_equal(grid.log_odds[:, 2, 2], FREE_LO)  # 360 beams, one update
    assert update.free_count.max() == 1 and update.occupied_count.max() == 1
    assert set(np.unique(grid.log_odds).tolist()) <= {0.0, float(FREE_LO), float(OCC_LO)}


def test_log_odds_are_clamped():
    model = LogOddsModel(occupied=0.85, free=-0.4, clamp=2.0)
    grid = AngleGrid(UNIT, model=model)
    for _ in range(10):
        grid.insert_scan(*ROBOT, CROSS_ANGLES, CROSS_RANGES, z_max_m=10.0)
    expected = np.sign(expected_cross(4)) * np.float32(2.0)
    np.testing.assert_array_equal(grid.log_odds, expected)


def test_custom_update_values_are_used():
    grid = AngleGrid(UNIT, model=LogOddsModel(occupied=1.5, free=-0.25))
    grid.insert_scan(*ROBOT, CROSS_ANGLES, CROSS_RANGES, z_max_m=10.0)
    assert grid.log_odds[W, 2, 6] == np.float32(1.5)
    assert grid.log_odds[E, 2, 4] == np.float32(-0.25)


def test_missing_and_non_positive_ranges_are_skipped():
    grid = AngleGrid(UNIT)
    update = grid.insert_scan(
        *ROBOT, CROSS_ANGLES, np.array([np.nan, 0.0, -1.0, np.nan]), z_max_m=10.0
    )
    assert not update.changed_mask().any()
    assert not grid.log_odds.any()


@pytest.mark.parametrize("rng", [3.0, 3.0 + 1e-9, 7.5, np.inf])
def test_ranges_at_or_beyond_z_max_are_free_up_to_z_max(rng):
    grid = AngleGrid(UNIT)
    update = grid.insert_scan(*ROBOT, np.array([0.0]), np.array([rng]), z_max_m=3.0)
    assert update.occupied_count.sum() == 0
    # (2.5, 2.5) -> (5.5, 2.5): the end cell (2, 5) is free too.
    expected = np.zeros_like(grid.log_odds)
    expected[:, 2, 2:6] = FREE_LO
    np.testing.assert_array_equal(grid.log_odds, expected)


def test_a_hit_outside_the_grid_frees_up_to_the_border_only():
    grid = AngleGrid(UNIT)
    grid.insert_scan(6.5, 2.5, np.array([0.0]), np.array([4.0]), z_max_m=10.0)
    expected = np.zeros_like(grid.log_odds)
    expected[:, 2, 6:8] = FREE_LO
    np.testing.assert_array_equal(grid.log_odds, expected)


def test_updates_from_other_geometries_or_layer_counts_are_refused():
    update = AngleGrid(UNIT).scan_update(*ROBOT, CROSS_ANGLES, CROSS_RANGES, z_max_m=10.0)
    with pytest.raises(ValueError):
        AngleGrid(GridGeometry(0.0, 0.0, 1.0, rows=6, cols=9)).apply(update)
    with pytest.raises(ValueError):
        AngleGrid(UNIT, layers=1).apply(update)
    with pytest.raises(ValueError):
        AngleGrid(UNIT).scan_update(*ROBOT, CROSS_ANGLES, CROSS_RANGES[:2], z_max_m=10.0)


# --- scan insertion against a per-beam oracle ------------------------------------------------

FINE = GridGeometry(-1.0, -1.0, 0.05, rows=40, cols=48)
ranges_st = st.one_of(
    st.floats(0.01, 1.6),
    st.sampled_from([np.nan, 0.0, -0.3, 1.5, 2.0, np.inf]),
)


def _clip_length(x0, y0, x1, y1, col, row, margin=0.0) -> float:
    """Length (cell units) of the segment inside the unit cell grown by `margin` on every
    side (shrunk if negative; Liang-Barsky)."""
    t0, t1 = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    lo_x, hi_x, lo_y, hi_y = col - margin, col + 1 + margin, row - margin, row + 1 + margin
    for p, q in ((-dx, x0 - lo_x), (dx, hi_x - x0), (-dy, y0 - lo_y), (dy, hi_y - y0)):
        if p == 0:
            if q < 0:
                return 0.0
            continue
        t = q / p
        if p < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
    return max(0.0, t1 - t0) * math.hypot(dx, dy)


CLIP_TOL_CELLS = 1e-6
"""A beam that goes no deeper than this into a cell passed within rounding of its edge or
corner."""


def _grazed_cells(gx, gy, ex, ey, geometry) -> list:
    """(row, col) of the cells the segment passes within CLIP_TOL_CELLS of without going
    deeper into them than that: along a grid line or past a corner, within rounding, where
    crossed and not crossed are both right. The sensor's own cell is never among them."""
    tol = CLIP_TOL_CELLS
    own = (math.floor(gy), math.floor(gx))
    rows = range(
        max(0, math.floor(min(gy, ey)) - 1), min(geometry.rows, math.floor(max(gy, ey)) + 2)
    )
    cols = range(
        max(0, math.floor(min(gx, ex)) - 1), min(geometry.cols, math.floor(max(gx, ex)) + 2)
    )
    return [
        (row, col)
        for row in rows
        for col in cols
        if (row, col) != own
        and _clip_length(gx, gy, ex, ey, col, row, tol) > 0
        and _clip_length(gx, gy, ex, ey, col, row, -tol) == 0
    ]


def oracle_codes(geometry, layers, x, y, angles, ranges, z_max):
    """(free, occupied) bool (L, rows, cols) by the SPEC 1.1 rules, one beam at a time.

    End rules of grid.py: a hit ends just behind the measured surface, a no-return just
    short of z_max, and a cell the beam only touches at a corner is not crossed (but the
    sensor's own cell always is). Also returns the cells a beam passes within CLIP_TOL_CELLS
    of without going deeper (past a corner or along a grid line): within rounding, where
    either answer is right.
    """
    free = np.zeros((layers, *geometry.shape), dtype=bool)
    occupied = np.zeros_like(free)
    grazed = np.zeros(geometry.shape, dtype=bool)
    gx = (x - geometry.origin_x_m) / geometry.resolution_m
    gy = (y - geometry.origin_y_m) / geometry.resolution_m
    z_cells = z_max / geometry.resolution_m
    for angle, rng in zip(angles, ranges, strict=True):
        if not rng > 0:
            continue
        rng_cells = rng / geometry.resolution_m
        hit = rng_cells < z_cells
        length = rng_cells + HIT_NUDGE_CELLS if hit else z_cells - HIT_NUDGE_CELLS
        ex, ey = gx + length * math.cos(angle), gy + length * math.sin(angle)
        cells = segment_cells(gx, gy, ex, ey, geometry.rows, geometry.cols)
        end_inside = len(cells) and tuple(cells[-1]) == (math.floor(ey), math.floor(ex))
        if hit and end_inside:
            occupied[incidence_layer(angle, layers), cells[-1][0], cells[-1][1]] = True
            cells = cells[:-1]
        # The sensor's own cell is crossed even when the sensor sits on its corner.
        clips = [_clip_length(gx, gy, ex, ey, rc[1], rc[0]) for rc in cells]
        crossed = [tuple(rc) for k, rc in enumerate(cells) if k == 0 or clips[k] > 1e-7]
        for row, col in crossed:
            free[:, row, col] = True
        for row, col in _grazed_cells(gx, gy, ex, ey, geometry):
            grazed[row, col] = True
    return free & ~occupied, occupied, grazed


@settings(deadline=None, max_examples=60)
@given(
    st.floats(-1.5, 1.6),
    st.floats(-1.5, 1.2),
    st.lists(st.tuples(st.floats(0, 2 * math.pi), ranges_st), min_size=1, max_size=40),
    st.sampled_from([1, 4]),
)
@example(x=0.0, y=1e-9, beams=[(4.0, 1.0)], layers=1)
@example(x=0.0, y=0.0, beams=[(8.256406372024711e-11, 1.0)], layers=1)
def test_scan_update_matches_the_per_beam_oracle(x, y, beams, layers):
    angles = np.array([a for a, _ in beams])
    ranges = np.array([r for _, r in beams])
    grid = AngleGrid(FINE, layers=layers)
    update = grid.scan_update(x, y, angles, ranges, z_max_m=1.5)
    free, occupied, grazed = oracle_codes(FINE, layers, x, y, angles, ranges, 1.5)
    got_free = np.zeros_like(free)
    got_occ = np.zeros_like(occupied)
    h, w = update.free_count.shape[1:]
    window = (slice(None), slice(update.row0, update.row0 + h), slice(update.col0, update.col0 + w))
    got_free[window] = update.free_count > 0
    got_occ[window] = update.occupied_count > 0
    np.testing.assert_array_equal(got_occ, occupied)
    # x = 0, y = 1e-9 (a sensor 2e-8 cells off a corner), one beam at 4 rad: it crosses the
    # neighbouring cell for 2.6e-8 cells, which the kernel counts and this oracle did not.
    # x = y = 0, one beam at 8e-11 rad: it runs along a grid line, under 2e-9 cells inside
    # the row above for 20 cells, which this oracle counted and the kernel did not.
    np.testing.assert_array_equal(got_free[:, ~grazed], free[:, ~grazed])
    assert update.free_count.max(initial=0) <= 1 and update.occupied_count.max(initial=0) <= 1


@settings(deadline=None, max_examples=60)
@given(
    st.floats(-1.5, 1.6),
    st.floats(-1.5, 1.2),
    st.floats(-4.0, 4.0),
    st.lists(st.tuples(st.floats(0, 2 * math.pi), ranges_st), min_size=1, max_size=60),
    st.sampled_from([1, 2, 17, 63, 64, 65, 108, 127]),
    st.floats(5.0, 360.0),
    st.sampled_from([1, 4]),
)
def test_a_panoramas_update_is_the_sum_of_its_frames_scans(x, y, yaw, beams, scans, fov, layers):
    """Each frame counts once per cell and layer (the per-beam oracle above checks one
    scan), and the panorama adds its frames up, up to the 127 a sensor may have."""
    angles = np.array([a for a, _ in beams])
    ranges = np.array([r for _, r in beams])
    sensor = PanoramaSensor(scans, fov)
    grid = AngleGrid(FINE, layers=layers)
    update = grid.panorama_update(x, y, yaw, angles, ranges, 1.5, sensor)
    free = np.zeros_like(update.free_count, dtype=np.int64)
    occupied = np.zeros_like(free)
    for seen in sensor.windows(yaw, angles):
        scan = grid.scan_update(x, y, angles[seen], ranges[seen], 1.5)
        assert (scan.row0, scan.col0) == (update.row0, update.col0)
        free += scan.free_count
        occupied += scan.occupied_count
    np.testing.assert_array_equal(update.free_count, free)
    np.testing.assert_array_equal(update.occupied_count, occupied)


# --- collapsed view -------------------------------------------------------------------------


def logit(p: float) -> float:
    return math.log(p / (1 - p))


def test_collapsed_view_takes_the_max_over_layers_and_thresholds_it():
    g = GridGeometry(0.0, 0.0, 1.0, rows=1, cols=7)
    grid = AngleGrid(g)
    grid.log_odds[:] = -3.0
    grid.log_odds[2, 0, 0] = logit(0.66)  # one occupied layer makes the cell occupied
    grid.log_odds[:, 0, 1] = logit(0.64)  # just below the occupied threshold
    grid.log_odds[:, 0, 2] = logit(0.34)  # just below the free threshold
    grid.log_odds[:, 0, 3] = logit(0.36)  # just above it
    grid.log_odds[:, 0, 4] = 0.0  # never seen
    grid.log_odds[1, 0, 5] = 0.0  # free from three sides, unknown from one
    expected = [OCCUPIED, UNKNOWN, FREE, UNKNOWN, UNKNOWN, UNKNOWN, FREE]
    np.testing.assert_array_equal(grid.collapsed(), [expected])
    np.testing.assert_allclose(
        grid.max_probability()[0, :2], [0.66, 0.64], rtol=1e-6
    )  # p = max over layers
    assert grid.known_free_area_m2() == 2.0


def collapsed_oracle(log_odds: np.ndarray) -> np.ndarray:
    """The collapsed view as SPEC 1.1 states it, in numpy: max over layers, two masks."""
    top = log_odds.max(axis=0)
    out = np.full(top.shape, UNKNOWN, dtype=np.int8)
    out[top > logit(0.65)] = OCCUPIED
    out[top < logit(0.35)] = FREE
    return out


@settings(deadline=None, max_examples=100)
@given(st.integers(1, 4), st.integers(1, 9), st.integers(1, 9), st.integers(0, 2**32 - 1))
def test_collapsed_view_equals_the_numpy_oracle_even_at_the_thresholds(layers, rows, cols, seed):
    rng = np.random.default_rng(seed)
    at = [np.float32(logit(p)) for p in (0.65, 0.35)]
    # The thresholds in float32 and their neighbours, where a float64 comparison would differ.
    edges = [np.nextafter(t, d) for t in at for d in (-np.inf, np.inf)] + at
    values = np.concatenate([edges, rng.uniform(-5, 5, 8).astype(np.float32), [0.0, 5.0]])
    grid = AngleGrid(GridGeometry(0.0, 0.0, 1.0, rows=rows, cols=cols), layers)
    grid.log_odds[:] = rng.choice(values.astype(np.float32), size=grid.log_odds.shape)
    np.testing.assert_array_equal(grid.collapsed(), collapsed_oracle(grid.log_odds))


def test_collapsed_view_of_a_scanned_box():
    grid = AngleGrid(UNIT)
    grid.insert_scan(*ROBOT, CROSS_ANGLES, CROSS_RANGES, z_max_m=10.0)
    assert grid.collapsed()[2, 2] == UNKNOWN  # one free update (p = 0.40) is not enough
    for _ in range(2):
        grid.insert_scan(*ROBOT, CROSS_ANGLES, CROSS_RANGES, z_max_m=10.0)
    collapsed = grid.collapsed()
    assert collapsed[2, 6] == OCCUPIED and collapsed[5, 2] == OCCUPIED
    assert collapsed[2, 2] == FREE and collapsed[2, 5] == FREE
    assert collapsed[4, 6] == UNKNOWN
    prob = grid.probabilities()
    assert prob[W, 2, 6] == pytest.approx(1 / (1 + math.exp(-3 * 0.85)), rel=1e-6)
    assert prob[E, 2, 6] == 0.5  # the wall was not seen from the East


def test_invalid_models_and_grids_are_rejected():
    for kwargs in [{"occupied": -0.1}, {"free": 0.2}, {"clamp": 0.0}, {"p_free": 0.6}]:
        with pytest.raises(ValueError):
            LogOddsModel(**kwargs)
    with pytest.raises(ValueError):
        AngleGrid(UNIT, layers=0)


@settings(deadline=None, max_examples=100)
@given(st.integers(1, 4), st.integers(1, 6), st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_opaque_probabilities_block_only_the_free_sides_of_known_walls(layers, rows, cols, seed):
    """The oracle, cell by cell and layer by layer: on a cell the collapsed view calls
    occupied, a layer under the free threshold reads the cell's largest probability; every
    other layer, and every other cell, reads its own."""
    rng = np.random.default_rng(seed)
    at = [np.float32(logit(p)) for p in (0.65, 0.35)]
    edges = [np.nextafter(t, d) for t in at for d in (-np.inf, np.inf)] + at
    values = np.concatenate([edges, rng.uniform(-5, 5, 8).astype(np.float32), [0.0, 5.0, -5.0]])
    grid = AngleGrid(GridGeometry(0.0, 0.0, 1.0, rows=rows, cols=cols), layers)
    grid.log_odds[:] = rng.choice(values.astype(np.float32), size=grid.log_odds.shape)
    plain, opaque, states = grid.probabilities(), grid.opaque_probabilities(), grid.collapsed()
    for r in range(rows):
        for c in range(cols):
            top = plain[:, r, c].max()
            for k in range(layers):
                leaks = states[r, c] == OCCUPIED and grid.log_odds[k, r, c] < at[1]
                assert opaque[k, r, c] == (top if leaks else plain[k, r, c])
    assert opaque.dtype == np.float32


def test_a_wall_crossed_by_a_grazing_beam_still_stops_a_beam_from_that_side():
    grid = AngleGrid(GridGeometry(0.0, 0.0, 1.0, rows=1, cols=3))
    grid.log_odds[:, 0, 0] = -5.0  # free space
    grid.log_odds[:, 0, 1] = [-5.0, -5.0, -5.0, 5.0]  # a wall seen from the south only
    # From the west it read free (a grazing beam crossed it); the cell behind is unknown.
    opaque = grid.opaque_probabilities()
    assert opaque[W, 0, 1] == pytest.approx(1.0 / (1.0 + math.exp(-5.0)))
    assert opaque[S, 0, 1] == opaque[W, 0, 1]
    np.testing.assert_array_equal(opaque[:, 0, [0, 2]], grid.probabilities()[:, 0, [0, 2]])


def test_the_grids_logistic_is_the_plain_expression_bit_for_bit():
    """logistic() reuses one buffer; its float32 values are the expression's, on a grid's
    shape and on a 1-D run whose length is no multiple of a SIMD width; both within a
    float32 rounding of the float64 logistic."""
    rng = np.random.default_rng(7)
    extremes = np.array([0.0, -0.0, 1e-8, -88.0, 88.0, -20.0, 20.0], dtype=np.float32)
    for shape in [(4, 37, 53), (1013,)]:
        values = (rng.standard_normal(shape) * 6).astype(np.float32)
        values.flat[: len(extremes)] = extremes
        expected = (1.0 / (1.0 + np.exp(-values))).astype(np.float32)
        got = logistic(values)
        assert got.dtype == np.float32 and got.shape == values.shape
        np.testing.assert_array_equal(got.view(np.uint32), expected.view(np.uint32))
        exact = [1.0 / (1.0 + math.exp(-float(v))) for v in values.flat[:200]]
        np.testing.assert_allclose(got.flat[:200], exact, rtol=2e-7, atol=1e-45)
