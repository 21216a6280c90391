"""PNG bytes for the tests of the robots' uploads: real ones, and ones with any header."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np
from PIL import Image

from server.robots import checks


def png_of(pixels: np.ndarray) -> bytes:
    """A real PNG of uint8 (H, W, 3) (8-bit RGB), uint16 (H, W) (16-bit grey), uint8 (H, W)."""
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


def raw_png(width: int, height: int, bit_depth: int, colour_type: int, rows: bytes = b"") -> bytes:
    """A PNG with any IHDR (Pillow writes no 16-bit RGB and no 60000 x 60000 image)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    idat = chunk(b"IDAT", zlib.compress(rows)) if rows else b""
    return checks.PNG_MAGIC + chunk(b"IHDR", ihdr) + idat + chunk(b"IEND", b"")
