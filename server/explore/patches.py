"""Map patches (paper 2.3): a scan's update, serialized compactly for teammates."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from server.explore.geometry import GridGeometry
from server.explore.grid import GridUpdate

_MAGIC = b"VPT2"
_MAGIC_V1 = b"VPT1"  # every layer's free counts stored; still read
# magic, layers, row0, col0, h, w, grid rows, grid cols, origin x, origin y, res, occ, free
_HEADER = struct.Struct("<4sBiiHHiidddff")
SHARED_FREE = 0x80
"""Flag in the layers byte: the body's free counts are one layer, shared by all."""
ZLIB_LEVEL = 6
"""Measured on an office panorama: level 9 took 4x longer for 10 % fewer bytes."""


def serialize_patch(update: GridUpdate) -> bytes:
    """Bytes of a patch: a fixed header and the int8 update counts, zlib-compressed.

    The free and occupied counts per cell and layer carry the panorama's update exactly,
    so merging a patch equals inserting the panorama that made it. Free updates reach
    every layer alike (SPEC 1.1), so the body holds the free counts once when they are.
    """
    g = update.geometry
    layers, h, w = update.free_count.shape
    shared = layers > 1 and bool((update.free_count == update.free_count[:1]).all())
    header = _HEADER.pack(
        _MAGIC,
        layers | (SHARED_FREE if shared else 0),
        update.row0,
        update.col0,
        h,
        w,
        g.rows,
        g.cols,
        g.origin_x_m,
        g.origin_y_m,
        g.resolution_m,
        update.occupied,
        update.free,
    )
    free = update.free_count[:1] if shared else update.free_count
    counts = np.concatenate([free, update.occupied_count]).astype(np.int8)
    return header + zlib.compress(counts.tobytes(), ZLIB_LEVEL)


def deserialize_patch(data: bytes) -> GridUpdate:
    """Inverse of serialize_patch; raises ValueError on anything malformed."""
    if len(data) < _HEADER.size:
        raise ValueError(f"patch too short: {len(data)} bytes")
    fields = _HEADER.unpack_from(data)
    magic, layers, row0, col0, h, w, rows, cols, ox, oy, res, occupied, free_value = fields
    if magic not in (_MAGIC, _MAGIC_V1):
        raise ValueError("not a Vantage patch (bad magic)")
    shared = False
    if magic == _MAGIC:
        shared = bool(layers & SHARED_FREE)
        layers &= ~SHARED_FREE
    if layers == 0:
        raise ValueError("patch has no layers")
    try:
        raw = zlib.decompress(data[_HEADER.size :])
    except zlib.error as exc:
        raise ValueError(f"patch body is not valid zlib data: {exc}") from exc
    free_layers = 1 if shared else layers
    expected = (free_layers + layers) * h * w
    if len(raw) != expected:
        raise ValueError(f"patch body holds {len(raw)} counts, header says {expected}")
    counts = np.frombuffer(raw, dtype=np.int8)
    if counts.size and counts.min() < 0:
        raise ValueError("patch update counts must not be negative")
    free = counts[: free_layers * h * w].reshape(free_layers, h, w)
    occupied_count = counts[free_layers * h * w :].reshape(layers, h, w).copy()
    free_count = np.repeat(free, layers, axis=0) if shared else free.copy()
    geometry = GridGeometry(ox, oy, res, rows, cols)
    if row0 < 0 or col0 < 0 or row0 + h > rows or col0 + w > cols:
        raise ValueError("patch lies outside its grid")
    return GridUpdate(
        geometry, row0, col0, free_count, occupied_count, float(occupied), float(free_value)
    )
