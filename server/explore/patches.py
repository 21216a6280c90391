"""Map patches (paper 2.3): a scan's update, serialized compactly for teammates."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from server.explore.geometry import GridGeometry
from server.explore.grid import GridUpdate

_MAGIC = b"VPT1"
# magic, layers, row0, col0, h, w, grid rows, grid cols, origin x, origin y, res, occ, free
_HEADER = struct.Struct("<4sBiiHHiidddff")


def serialize_patch(update: GridUpdate) -> bytes:
    """Bytes of a patch: a fixed header and the int8 update counts, zlib-compressed.

    The free and occupied counts per cell and layer carry the panorama's update exactly,
    so merging a patch equals inserting the panorama that made it.
    """
    g = update.geometry
    layers, h, w = update.free_count.shape
    header = _HEADER.pack(
        _MAGIC,
        layers,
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
    counts = np.stack([update.free_count, update.occupied_count]).astype(np.int8)
    return header + zlib.compress(counts.tobytes(), 9)


def deserialize_patch(data: bytes) -> GridUpdate:
    """Inverse of serialize_patch; raises ValueError on anything malformed."""
    if len(data) < _HEADER.size:
        raise ValueError(f"patch too short: {len(data)} bytes")
    fields = _HEADER.unpack_from(data)
    magic, layers, row0, col0, h, w, rows, cols, ox, oy, res, occupied, free = fields
    if magic != _MAGIC:
        raise ValueError("not a Vantage patch (bad magic)")
    try:
        raw = zlib.decompress(data[_HEADER.size :])
    except zlib.error as exc:
        raise ValueError(f"patch body is not valid zlib data: {exc}") from exc
    if len(raw) != 2 * layers * h * w:
        raise ValueError(f"patch body holds {len(raw)} counts, header says {2 * layers * h * w}")
    counts = np.frombuffer(raw, dtype=np.int8).reshape(2, layers, h, w).copy()
    if counts.size and counts.min() < 0:
        raise ValueError("patch update counts must not be negative")
    geometry = GridGeometry(ox, oy, res, rows, cols)
    if row0 < 0 or col0 < 0 or row0 + h > rows or col0 + w > cols:
        raise ValueError("patch lies outside its grid")
    return GridUpdate(geometry, row0, col0, counts[0], counts[1], float(occupied), float(free))
