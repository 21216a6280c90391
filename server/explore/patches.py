"""Map patches (paper 2.3): a scan's update, serialized compactly for teammates."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from server.explore.geometry import GridGeometry
from server.explore.grid import ScanUpdate

_MAGIC = b"VPT1"
# magic, layers, row0, col0, h, w, grid rows, grid cols, origin x, origin y, res, occ, free
_HEADER = struct.Struct("<4sBiiHHiidddff")


def serialize_patch(update: ScanUpdate) -> bytes:
    """Bytes of a patch: a fixed header and the int8 codes, zlib-compressed.

    The codes (-1 free, 0 untouched, +1 occupied per cell and layer) carry the scan's
    update exactly, so merging a patch equals inserting the scan that made it.
    """
    g = update.geometry
    layers, h, w = update.codes.shape
    header = _HEADER.pack(
        _MAGIC, layers, update.row0, update.col0, h, w, g.rows, g.cols,
        g.origin_x_m, g.origin_y_m, g.resolution_m, update.occupied, update.free,
    )  # fmt: skip
    return header + zlib.compress(update.codes.astype(np.int8).tobytes(), 9)


def deserialize_patch(data: bytes) -> ScanUpdate:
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
    if len(raw) != layers * h * w:
        raise ValueError(f"patch body holds {len(raw)} codes, header says {layers * h * w}")
    codes = np.frombuffer(raw, dtype=np.int8).reshape(layers, h, w).copy()
    if codes.size and (codes.min() < -1 or codes.max() > 1):
        raise ValueError("patch codes must be -1, 0 or 1")
    geometry = GridGeometry(ox, oy, res, rows, cols)
    if row0 < 0 or col0 < 0 or row0 + h > rows or col0 + w > cols:
        raise ValueError("patch lies outside its grid")
    return ScanUpdate(geometry, row0, col0, codes, float(occupied), float(free))
