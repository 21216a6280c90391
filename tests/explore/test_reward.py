"""Panorama rewards: templates and direct traversal against exact per-beam CSQMI, the angle
grid's advantage, the independent beam subset and the incremental reward surface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.explore.beams import beam_templates, independent_beams
from server.explore.csqmi import BeamModel, beam_csqmi
from server.explore.geometry import GridGeometry
from server.explore.grid import AngleGrid, incidence_layer
from server.explore.raycast import segment_cells
from server.explore.reward import (
    RewardSurface,
    near_ranges,
    pose_beam_rewards,
    pose_reward,
    reward_at_cells,
)

RES = 0.05
MODEL = BeamModel()
MODEL_ARGS = (MODEL.sigma_m, MODEL.z_min_m, MODEL.z_max_m)


# --- a small world and its scans -------------------------------------------------------------


def box_entry(x, y, c, s, box):
    """Distance along (c, s) from (x, y) to where the ray enters the box, or inf."""
    x0, y0, x1, y1 = box
    t_lo, t_hi = 0.0, np.inf
    for p, d, lo, hi in ((x, c, x0, x1), (y, s, y0, y1)):
        if abs(d) < 1e-15:
            if not lo <= p <= hi:
                return np.inf
            continue
        ta, tb = sorted(((lo - p) / d, (hi - p) / d))
        t_lo, t_hi = max(t_lo, ta), min(t_hi, tb)
    return t_lo if t_lo <= t_hi else np.inf


def room_exit(x, y, c, s, room):
    x0, y0, x1, y1 = room
    tx = (x1 - x) / c if c > 1e-15 else (x0 - x) / c if c < -1e-15 else np.inf
    ty = (y1 - y) / s if s > 1e-15 else (y0 - y) / s if s < -1e-15 else np.inf
    return min(tx, ty)


def cast(x, y, angles, room, boxes=()):
    """Ranges from (x, y) to the room's walls and solid boxes, just inside the hit cell."""
    out = []
    for a in angles:
        c, s = math.cos(a), math.sin(a)
        hits = [room_exit(x, y, c, s, room)] + [box_entry(x, y, c, s, b) for b in boxes]
        out.append(min(hits) + 1e-3)
    return np.array(out)


ANGLES = 2 * math.pi * np.arange(360) / 360
GEOMETRY = GridGeometry(0.0, 0.0, RES, rows=200, cols=200)  # 10 m x 10 m
ROOM = (1.0, 1.5, 8.0, 7.0)
PILLAR = (4.0, 3.0, 4.6, 3.4)


def mapped_grid(layers: int) -> AngleGrid:
    """A room with a pillar, scanned from three places; unknown outside what they saw.

    +----------------------------+ y = 7.0
    |                            |
    |   a        [pillar]    b   |      scans at a, b, c (x marks the pillar)
    |              c             |
    +----------------------------+ y = 1.5
    x = 1.0                      x = 8.0
    """
    grid = AngleGrid(GEOMETRY, layers=layers)
    for x, y in [(2.0, 5.0), (6.5, 5.5), (4.3, 2.2)]:
        for _ in range(3):
            grid.insert_scan(x, y, ANGLES, cast(x, y, ANGLES, ROOM, [PILLAR]), MODEL.z_max_m)
    return grid


@pytest.fixture(scope="module", params=[4, 1], ids=["L4", "L1"])
def prob(request) -> np.ndarray:
    return mapped_grid(request.param).probabilities()


# --- oracles ----------------------------------------------------------------------------------


def occupancy_along(prob, layer, rows, cols) -> np.ndarray:
    """The beam's layer at the cells, 0.5 outside the grid."""
    _, n_rows, n_cols = prob.shape
    inside = (rows >= 0) & (rows < n_rows) & (cols >= 0) & (cols < n_cols)
    occ = np.full(len(rows), 0.5)
    occ[inside] = prob[layer, rows[inside], cols[inside]]
    return occ


def template_oracle(prob, row, col, templates) -> float:
    """Sum over the templates' beams of exact CSQMI on each beam's own cells."""
    layers = templates.layers_for(prob.shape[0])
    total = 0.0
    for b in range(templates.beam_count):
        cells = templates.beam_cells(b)
        occ = occupancy_along(prob, layers[b], row + cells[:, 0], col + cells[:, 1])
        dist = templates.resolution_m * np.hypot(cells[:, 0], cells[:, 1])
        total += beam_csqmi(occ, dist, *MODEL_ARGS)
    return total


def traversal_oracle_beams(prob, geometry, x, y, beams) -> list[float]:
    """Exact CSQMI of each beam over its own traversal from the (off-centre) point."""
    res = geometry.resolution_m
    gx, gy = (x - geometry.origin_x_m) / res, (y - geometry.origin_y_m) / res
    reach = MODEL.z_max_m / res
    angles = 2.0 * math.pi * np.arange(beams) / beams
    values = []
    for a, layer in zip(angles, incidence_layer(angles, prob.shape[0]), strict=True):
        cells = segment_cells(gx, gy, gx + reach * math.cos(a), gy + reach * math.sin(a))
        occ = occupancy_along(prob, layer, cells[:, 0], cells[:, 1])
        dist = res * np.hypot(cells[:, 1] + 0.5 - gx, cells[:, 0] + 0.5 - gy)
        values.append(beam_csqmi(occ, dist, *MODEL_ARGS))
    return values


def traversal_oracle(prob, geometry, x, y, beams) -> float:
    """Sum of exact CSQMI over each beam's own traversal from the (off-centre) point."""
    return sum(traversal_oracle_beams(prob, geometry, x, y, beams))


# --- templates and rewards at cell centres ----------------------------------------------------


def test_templates_are_the_traversals_from_a_cell_centre():
    templates = beam_templates(72, RES)
    np.testing.assert_array_equal(templates.angles_rad, 2 * math.pi * np.arange(72) / 72)
    reach = MODEL.z_max_m / RES
    for b, a in enumerate(templates.angles_rad):
        expected = segment_cells(0.5, 0.5, 0.5 + reach * math.cos(a), 0.5 + reach * math.sin(a))
        np.testing.assert_array_equal(templates.beam_cells(b), expected)


# Interior poses (the fast flat-offset path), poses by the border and in the corners, where
# beams leave the grid and read 0.5, and one outside the room.
POSES = [(100, 100), (95, 60), (60, 140), (0, 0), (199, 3), (2, 120), (150, 197), (130, 30)]


def test_template_rewards_equal_exact_csqmi_per_beam(prob):
    templates = beam_templates(360, RES)
    cells = np.array(POSES[:4])
    rewards, bounds = reward_at_cells(prob, cells, templates)
    expected = np.array([template_oracle(prob, r, c, templates) for r, c in cells])
    assert expected.min() > 0.05 and expected.max() > 50  # a mapped room and the unknown
    np.testing.assert_allclose(rewards, expected, rtol=1e-9)
    assert np.all(np.abs(rewards - expected) <= bounds + 1e-12)


def test_template_rewards_with_fewer_beams_at_more_poses(prob):
    templates = beam_templates(60, RES)
    cells = np.array(POSES)
    rewards, _ = reward_at_cells(prob, cells, templates)
    expected = [template_oracle(prob, r, c, templates) for r, c in cells]
    np.testing.assert_allclose(rewards, expected, rtol=1e-9)


def test_reward_at_no_cells_is_empty(prob):
    rewards, bounds = reward_at_cells(prob, np.empty((0, 2), dtype=int), beam_templates(60, RES))
    assert rewards.shape == bounds.shape == (0,)


@pytest.mark.parametrize(("x", "y"), [(3.1234, 4.5678), (0.0123, 9.97), (5.0, 5.0), (-0.3, 2.0)])
def test_pose_reward_off_centre_equals_exact_csqmi_per_traversal(prob, x, y):
    reward, bound = pose_reward(prob, GEOMETRY, x, y, beams=90)
    expected = traversal_oracle(prob, GEOMETRY, x, y, beams=90)
    assert reward == pytest.approx(expected, rel=1e-9)
    assert abs(reward - expected) <= bound + 1e-12


def test_pose_beam_rewards_equal_exact_csqmi_beam_by_beam(prob):
    values, bounds = pose_beam_rewards(prob, GEOMETRY, 3.1234, 4.5678, beams=90)
    expected = np.array(traversal_oracle_beams(prob, GEOMETRY, 3.1234, 4.5678, beams=90))
    assert values.shape == bounds.shape == (90,) and expected.max() > 0.1
    np.testing.assert_allclose(values, expected, rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(values - expected) <= bounds + 1e-12)


def test_pose_reward_at_a_cell_centre_agrees_with_the_templates(prob):
    row, col = 100, 100
    x, y = GEOMETRY.world_from_cell(row, col)
    direct, _ = pose_reward(prob, GEOMETRY, float(x), float(y), beams=90)
    via_templates, _ = reward_at_cells(prob, np.array([[row, col]]), beam_templates(90, RES))
    assert direct == pytest.approx(via_templates[0], rel=1e-9)


# --- the angle grid sees walls from new sides -------------------------------------------------


def test_the_angle_grid_rewards_viewing_a_known_wall_from_a_new_side():
    """A free-standing wall, one cell thick, scanned from the West (w) and from the North
    and South of its East side (n, s). Its East face was only seen at steep angles (the N
    and S layers), so from E the angle grid still has the wall's E layer to learn; the
    classic grid believes the wall is known. From W both see the same known face.

        +-----------------------------------+
        |                  n                |
        |   w    W         #      E         |   # the wall, 0.05 m x 2 m
        |                  s                |
        +-----------------------------------+
    """
    geometry = GridGeometry(0.0, 0.0, RES, rows=120, cols=200)
    room, wall = (0.5, 0.5, 9.5, 5.5), (4.0, 2.0, 4.05, 4.0)
    scans = [(2.5, 3.0), (2.0, 2.5), (2.5, 3.6), (4.8, 5.0), (4.8, 1.0)]
    grids = {layers: AngleGrid(geometry, layers=layers) for layers in (4, 1)}
    for grid in grids.values():
        for x, y in scans:
            for _ in range(4):
                grid.insert_scan(x, y, ANGLES, cast(x, y, ANGLES, room, [wall]), MODEL.z_max_m)
    wall_cells = np.s_[40:80, 80]
    east_layer = grids[4].log_odds[0][wall_cells]
    assert np.all(east_layer <= 0) and np.mean(east_layer == 0) > 0.8  # never seen head-on
    assert np.all(grids[1].collapsed()[wall_cells] == 1)  # the classic grid knows the wall
    templates = beam_templates(360, RES)
    cells = np.array([geometry.cell_of_point(3.0, 3.0), geometry.cell_of_point(5.0, 3.0)])
    (west4, east4), (west1, east1) = (
        reward_at_cells(grids[layers].probabilities(), cells, templates)[0] for layers in (4, 1)
    )
    assert east4 - east1 > 5.0  # nats: the wall's unseen East layer
    assert east4 - east1 > 10 * abs(west4 - west1)


# --- the independent beam subset -------------------------------------------------------------


def far_cells(templates, b) -> set[tuple[int, int]]:
    cells = templates.beam_cells(b)
    d = templates.resolution_m * np.hypot(cells[:, 0], cells[:, 1])
    return {tuple(rc) for rc in cells[d > MODEL.z_min_m].tolist()}


def test_the_independent_subset_follows_its_documented_rule():
    every = beam_templates(360, RES)
    subset = beam_templates(360, RES, None, "independent")
    assert 0 < subset.beam_count < 360
    kept = [round(float(a) / (2 * math.pi) * 360) for a in subset.angles_rad]
    assert kept == sorted(kept)
    np.testing.assert_array_equal(subset.angles_rad, every.angles_rad[kept])
    claimed: set[tuple[int, int]] = set()
    for b in range(360):
        far = far_cells(every, b)
        shared = len(far & claimed) / len(far)
        if b in kept:  # at most half of a kept beam's cells beyond z_min were already crossed
            assert shared <= 0.5
            claimed |= far
        else:  # and a beam is dropped only when more than half were
            assert shared > 0.5
    for i, b in enumerate(kept):
        np.testing.assert_array_equal(subset.beam_cells(i), every.beam_cells(b))


def test_the_independent_subset_is_deterministic():
    reach = MODEL.z_max_m / RES
    angles = 2 * math.pi * np.arange(360) / 360
    cells = [
        segment_cells(0.5, 0.5, 0.5 + reach * math.cos(a), 0.5 + reach * math.sin(a))
        for a in angles
    ]
    first = independent_beams(cells, MODEL, RES)
    np.testing.assert_array_equal(first, independent_beams(cells, MODEL, RES))
    beam_templates.cache_clear()
    np.testing.assert_array_equal(
        beam_templates(360, RES, None, "independent").angles_rad, angles[first]
    )


def test_the_independent_subset_rewards_less_than_all_beams(prob):
    cells = np.array(POSES[:3])
    every = reward_at_cells(prob, cells, beam_templates(360, RES))[0]
    subset = reward_at_cells(prob, cells, beam_templates(360, RES, None, "independent"))[0]
    assert np.all(subset > 0) and np.all(subset < every)


def test_unknown_subsets_are_refused():
    with pytest.raises(ValueError):
        beam_templates(360, RES, None, "some")
    with pytest.raises(ValueError):
        beam_templates(0, RES)


# --- the incremental reward surface -----------------------------------------------------------


def test_the_surface_recomputes_only_the_beams_that_read_changed_cells():
    """A 2 m x 12 m corridor; a scan at its West end can only change poses within
    z_max + res of the cells it touched, and of those only the beams that read a changed
    cell. Every cached reward then equals a full recomputation exactly."""
    geometry = GridGeometry(0.0, 0.0, RES, rows=40, cols=240)
    corridor = (0.0, 0.0, 12.0, 2.0)
    grid = AngleGrid(geometry)
    for x in (6.0, 9.0):
        grid.insert_scan(x, 1.0, ANGLES, cast(x, 1.0, ANGLES, corridor), MODEL.z_max_m)
    surface = RewardSurface.for_grid(geometry, beams=360)
    poses = np.argwhere(np.ones(geometry.shape, dtype=bool))[::3]
    before = surface.evaluate(grid.probabilities(), poses).copy()
    assert not np.isnan(before).any()

    update = grid.insert_scan(1.0, 1.0, ANGLES, cast(1.0, 1.0, ANGLES, corridor), MODEL.z_max_m)
    changed = update.changed_mask()
    changed_cells = np.argwhere(changed)
    gap = np.hypot(
        poses[:, None, 0] - changed_cells[None, :, 0], poses[:, None, 1] - changed_cells[None, :, 1]
    ).min(axis=1)
    near = gap * RES <= MODEL.z_max_m + RES
    assert 0 < near.sum() < len(poses)

    stale_count = surface.invalidate(changed)
    cached = surface.rewards[poses[:, 0], poses[:, 1]]
    stale = np.isnan(cached)
    assert stale_count == stale.sum() > 0
    assert not (stale & ~near).any()  # nothing out of reach is touched
    np.testing.assert_array_equal(cached[~stale], before[~stale])
    # Beams pointing away from the West end read no changed cell and are kept.
    assert 0 < surface.stale_beams < 360 * stale.sum()

    prob = grid.probabilities()
    after = surface.evaluate(prob, poses)
    full, _ = reward_at_cells(prob, poses, surface.templates)
    np.testing.assert_array_equal(after, full)
    assert not np.allclose(after[stale], before[stale])  # the scan did change nearby rewards
    assert surface.invalidate(np.zeros(geometry.shape, dtype=bool)) == 0


@pytest.mark.parametrize("patch", [(0, 60, 0, 60), (44, 52, 3, 9)], ids=["scattered", "a patch"])
def test_the_beam_check_matches_a_brute_force_oracle(patch):
    """Which beams go stale after a change, against walking every template beam in Python:
    a beam is stale exactly when one of the cells it read changed. The changes are scattered
    over the grid, or all in one corner (as a panorama's are), where most poses are out of
    their reach."""
    size = 60 if patch[1] == 60 else 150
    geometry = GridGeometry(0.0, 0.0, RES, rows=size, cols=size)
    rng = np.random.default_rng(3)
    prob = rng.choice([0.0067, 0.5, 0.9933], size=(4, size, size)).astype(np.float32)
    surface = RewardSurface.for_grid(geometry, beams=72)
    poses = rng.integers(0, size, size=(40 if size == 60 else 300, 2))
    poses = np.unique(poses, axis=0)
    surface.evaluate(prob, poses)
    changed = np.zeros((size, size), dtype=bool)
    r0, r1, c0, c1 = patch
    changed[rng.integers(r0, r1, 12), rng.integers(c0, c1, 12)] = True
    reads, _ = surface.beam_state(poses)
    surface.invalidate(changed)
    _, dirty = surface.beam_state(poses)
    t = surface.templates
    expected = np.zeros_like(dirty)
    for i, (r0, c0) in enumerate(poses):
        for b in range(t.beam_count):
            cells = t.beam_cells(b)[: reads[i, b]]
            rr, cc = r0 + cells[:, 0], c0 + cells[:, 1]
            inside = (rr >= 0) & (rr < size) & (cc >= 0) & (cc < size)
            expected[i, b] = changed[rr[inside], cc[inside]].any()
    np.testing.assert_array_equal(dirty, expected)
    assert expected.any() and not expected.all()


def test_the_surface_refuses_templates_of_another_resolution():
    with pytest.raises(ValueError):
        RewardSurface(GridGeometry(0.0, 0.0, 0.1, 10, 10), beam_templates(60, RES))


@pytest.mark.parametrize(("beams", "res"), [(360, 0.05), (90, 0.04), (720, 0.1)])
def test_near_ranges_are_each_beams_near_prefix_and_kernel_reach(beams, res):
    """The kernels sum the near group over the first near_count elements and the kernel to
    mean 0 up to k_end: checked element by element against the templates' own arrays."""
    t = beam_templates(beams, res)
    near_count, k_end = near_ranges(t)
    for b in range(t.beam_count):
        lo, hi = t.elem_start[b], t.elem_start[b + 1]
        near = t.near[lo:hi] > 0
        assert near[: near_count[b]].all() and not near[near_count[b] :].any()
        nonzero = np.flatnonzero(t.k_near[lo:hi])
        assert k_end[b] == (nonzero.max() + 1 if len(nonzero) else 0)
        assert not len(nonzero) or nonzero.min() >= near_count[b]
        # The band holds no pair with a near element, so it may start at near_count.
        width = t.band_width[b]
        band = t.band_k[t.band_start[b] : t.band_start[b + 1]].reshape(width, hi - lo)
        assert not band[:, : near_count[b]].any()
