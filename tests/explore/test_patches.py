"""Map patches: merging one equals inserting its scan; compact; malformed bytes are refused."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from server.explore.geometry import GridGeometry
from server.explore.grid import AngleGrid, GridUpdate, LogOddsModel
from server.explore.patches import deserialize_patch, serialize_patch

GEOMETRY = GridGeometry(-1.5, -2.0, 0.05, rows=160, cols=200)
ROOM = (0.0, 0.0, 7.0, 4.0)  # x0, y0, x1, y1 of a rectangular room (m)
Z_MAX = 4.5
ANGLES = 2 * math.pi * np.arange(360) / 360


def room_ranges(x, y, angles, room=ROOM) -> np.ndarray:
    """Ranges from (x, y) inside the room to its walls; beyond Z_MAX they are no-returns."""
    x0, y0, x1, y1 = room
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (x1 - x) / c, np.where(c < 0, (x0 - x) / c, np.inf))
        ty = np.where(s > 0, (y1 - y) / s, np.where(s < 0, (y0 - y) / s, np.inf))
    return np.minimum(tx, ty) + 1e-3  # just past the wall line: the wall's cell


def teammate_grid() -> AngleGrid:
    """A grid that already holds other observations, some of them clamped."""
    grid = AngleGrid(GEOMETRY)
    for x, y in [(5.5, 3.0), (6.2, 0.7), (1.0, 3.2)]:
        grid.insert_scan(x, y, ANGLES, room_ranges(x, y, ANGLES), Z_MAX)
    for _ in range(14):  # drive part of the room into the clamp
        grid.insert_scan(5.5, 3.0, ANGLES, room_ranges(5.5, 3.0, ANGLES), Z_MAX)
    assert grid.log_odds.min() == -grid.model.clamp
    return grid


@pytest.fixture(scope="module")
def teammate() -> AngleGrid:
    return teammate_grid()


def test_merging_a_patch_equals_inserting_the_scan_on_another_grid(teammate):
    own = AngleGrid(GEOMETRY)
    x, y = 2.0, 1.5
    ranges = room_ranges(x, y, ANGLES)
    ranges[::17] = np.nan  # a few dropped returns
    update = own.insert_scan(x, y, ANGLES, ranges, Z_MAX)

    direct = teammate.copy()
    direct.insert_scan(x, y, ANGLES, ranges, Z_MAX)
    merged = teammate.copy()
    merged.apply(deserialize_patch(serialize_patch(update)))

    assert not np.array_equal(merged.log_odds, teammate.log_odds)
    np.testing.assert_array_equal(merged.log_odds, direct.log_odds)


def test_merging_a_panorama_patch_equals_inserting_the_panorama(teammate):
    own = AngleGrid(GEOMETRY)
    x, y = 3.0, 2.5
    update = own.insert_panorama(x, y, 0.1, ANGLES, room_ranges(x, y, ANGLES), Z_MAX)
    direct = teammate.copy()
    direct.insert_panorama(x, y, 0.1, ANGLES, room_ranges(x, y, ANGLES), Z_MAX)
    merged = teammate.copy()
    merged.apply(deserialize_patch(serialize_patch(update)))
    np.testing.assert_array_equal(merged.log_odds, direct.log_odds)
    assert update.free_count.max() > 1  # overlapping frames: counts, not just codes


def test_the_patch_round_trip_keeps_every_field():
    update = AngleGrid(GEOMETRY).scan_update(2.0, 1.5, ANGLES, room_ranges(2.0, 1.5, ANGLES), Z_MAX)
    back = deserialize_patch(serialize_patch(update))
    assert back.geometry == update.geometry
    assert (back.row0, back.col0) == (update.row0, update.col0)
    np.testing.assert_array_equal(back.free_count, update.free_count)
    np.testing.assert_array_equal(back.occupied_count, update.occupied_count)
    assert np.float32(back.occupied) == np.float32(update.occupied)
    assert np.float32(back.free) == np.float32(update.free)


def test_free_counts_that_differ_between_layers_round_trip():
    """The body stores free counts once only when every layer has the same ones."""
    rng = np.random.default_rng(2)
    free = rng.integers(0, 20, size=(4, 6, 7)).astype(np.int8)
    occupied = rng.integers(0, 5, size=(4, 6, 7)).astype(np.int8)
    for free_count in (free, np.repeat(free[:1], 4, axis=0)):
        update = GridUpdate(GEOMETRY, 10, 20, free_count, occupied, 0.85, -0.4)
        back = deserialize_patch(serialize_patch(update))
        np.testing.assert_array_equal(back.free_count, free_count)
        np.testing.assert_array_equal(back.occupied_count, occupied)
    shared = serialize_patch(GridUpdate(GEOMETRY, 10, 20, free_count, occupied, 0.85, -0.4))
    assert len(shared) < len(
        serialize_patch(GridUpdate(GEOMETRY, 10, 20, free, occupied, 0.85, -0.4))
    )


def test_version_1_patches_are_still_read(good):
    """VPT1 bodies hold every layer's free counts, then the occupied ones."""
    update = deserialize_patch(good)
    header = bytearray(header_of(good))
    header[:4] = b"VPT1"
    header[4] = update.free_count.shape[0]  # no shared-free flag in version 1
    body = np.stack([update.free_count, update.occupied_count]).astype(np.int8).tobytes()
    old = deserialize_patch(bytes(header) + zlib.compress(body))
    np.testing.assert_array_equal(old.free_count, update.free_count)
    np.testing.assert_array_equal(old.occupied_count, update.occupied_count)


def test_patches_keep_the_senders_update_values(teammate):
    sender = AngleGrid(GEOMETRY, model=LogOddsModel(occupied=1.2, free=-0.7))
    update = sender.insert_scan(2.0, 1.5, ANGLES, room_ranges(2.0, 1.5, ANGLES), Z_MAX)
    merged = AngleGrid(GEOMETRY)
    merged.apply(deserialize_patch(serialize_patch(update)))
    np.testing.assert_array_equal(merged.log_odds, sender.log_odds)


def test_a_360_beam_scan_patch_is_small():
    update = AngleGrid(GEOMETRY).scan_update(2.0, 1.5, ANGLES, room_ranges(2.0, 1.5, ANGLES), Z_MAX)
    size = len(serialize_patch(update))
    raw = 2 * update.free_count.size
    print(f"patch of a 360-beam scan (res 0.05 m, z_max 4.5 m): {size} bytes (raw counts {raw})")
    assert size < 20_000


# --- malformed bytes ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good() -> bytes:
    update = AngleGrid(GEOMETRY).scan_update(2.0, 1.5, ANGLES, room_ranges(2.0, 1.5, ANGLES), Z_MAX)
    return serialize_patch(update)


def header_of(data: bytes) -> bytes:
    """The fixed header: everything before the zlib stream that ends the patch."""
    for k in range(len(data)):
        try:
            zlib.decompress(data[k:])
        except zlib.error:
            continue
        return data[:k]
    raise AssertionError("no zlib body found")


def test_truncated_patches_are_refused(good):
    for cut in [0, 3, 10, len(header_of(good)) - 1, len(header_of(good)) + 2, len(good) - 5]:
        with pytest.raises(ValueError):
            deserialize_patch(good[:cut])


def test_bad_magic_is_refused(good):
    with pytest.raises(ValueError, match="magic"):
        deserialize_patch(b"XPT1" + good[4:])


def test_a_body_that_is_not_zlib_is_refused(good):
    with pytest.raises(ValueError, match="zlib"):
        deserialize_patch(header_of(good) + b"certainly not zlib")


def test_a_body_of_the_wrong_length_is_refused(good):
    body = zlib.decompress(good[len(header_of(good)) :])
    for wrong in [body[:-1], body + b"\x00"]:
        with pytest.raises(ValueError):
            deserialize_patch(header_of(good) + zlib.compress(wrong))


def test_counts_out_of_range_are_refused(good):
    body = bytearray(zlib.decompress(good[len(header_of(good)) :]))
    body[len(body) // 3] = 0xFF  # int8 -1: a negative update count
    with pytest.raises(ValueError):
        deserialize_patch(header_of(good) + zlib.compress(bytes(body)))


def test_a_patch_outside_its_grid_is_refused():
    counts = np.zeros((4, 3, 3), dtype=np.int8)
    counts[0, 1, 1] = 1
    small = GridGeometry(0.0, 0.0, 0.05, rows=5, cols=5)
    for row0, col0 in [(3, 0), (0, 4), (-1, 0)]:
        update = GridUpdate(small, row0, col0, counts, counts, 0.85, -0.4)
        with pytest.raises(ValueError):
            deserialize_patch(serialize_patch(update))
