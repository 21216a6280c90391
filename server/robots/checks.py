"""What the server checks of a robot's values beyond the messages' types: that poses lie
on the mission's map, and that a panorama's parts are complete, well formed and match its
header (PNGs decoded in full, scans finite and within range), before anything is stored."""

from __future__ import annotations

import io
import struct
import zlib
from typing import NamedTuple

import numpy as np
from PIL import Image, UnidentifiedImageError

from server.robots.protocol import (
    PanoramaUpload,
    ProtocolError,
    decode_scan,
)

POSE_MARGIN_M = 5.0


class MapBounds(NamedTuple):
    """A mission map's extent, map frame, metres."""

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float


def check_pose_in_map(
    x_m: float, y_m: float, bounds: MapBounds, margin_m: float = POSE_MARGIN_M
) -> None:
    """A reported position lies on the map or within margin_m of it (ProtocolError if not)."""
    b = bounds
    inside_x = b.x_min_m - margin_m <= x_m <= b.x_max_m + margin_m
    if not (inside_x and b.y_min_m - margin_m <= y_m <= b.y_max_m + margin_m):
        raise ProtocolError(
            f"pose ({x_m:.6g}, {y_m:.6g}) m is more than {margin_m:g} m outside the map "
            f"(x {b.x_min_m:g}..{b.x_max_m:g}, y {b.y_min_m:g}..{b.y_max_m:g} m)"
        )


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PANORAMA_PARTS = ("color", "depth", "scan")
_PNG_KIND = {"color": (8, 2, "8-bit RGB"), "depth": (16, 0, "16-bit greyscale")}
"""Each image part's PNG bit depth, colour type and name (docs/protocol.md)."""
_PIL_MODES = {"color": ("RGB",), "depth": ("I;16", "I")}
_COLOUR_TYPES = {0: "greyscale", 2: "RGB", 3: "palette", 4: "greyscale+alpha", 6: "RGBA"}


def _check_png_header(part: str, data: bytes, header: PanoramaUpload) -> None:
    """The part is a PNG whose IHDR gives the header's size and the part's pixel format.

    Reading the IHDR (the first chunk, at a fixed offset) costs nothing and comes before
    any decoding, so a PNG that declares 60000 x 60000 px is refused unopened.
    """
    if not data.startswith(PNG_MAGIC):
        raise ProtocolError(f"panorama part {part} is not a PNG")
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise ProtocolError(f"panorama part {part} is a PNG without its IHDR chunk")
    width, height, bits, colour_type = struct.unpack(">IIBB", data[16:26])
    if (width, height) != (header.width, header.height):
        raise ProtocolError(
            f"panorama part {part} is {width} x {height} px, "
            f"the header says {header.width} x {header.height}"
        )
    want_bits, want_type, want = _PNG_KIND[part]
    if (bits, colour_type) != (want_bits, want_type):
        kind = _COLOUR_TYPES.get(colour_type, f"colour type {colour_type}")
        raise ProtocolError(f"panorama part {part} is a {bits}-bit {kind} PNG, not {want}")


_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
          (0, 1, 1, 2))  # fmt: skip
"""Adam7's passes: (first column, first row, column step, row step)."""


def _filtered_bytes(width: int, height: int, pixel_bytes: int, interlaced: bool) -> int:
    """The length of a PNG's decompressed image data: each row of each pass, plus its
    filter byte."""
    if not interlaced:
        return height * (1 + width * pixel_bytes)
    total = 0
    for c0, r0, dc, dr in _ADAM7:
        cols, rows = -(-(width - c0) // dc), -(-(height - r0) // dr)
        if cols > 0 and rows > 0:
            total += rows * (1 + cols * pixel_bytes)
    return total


def _check_png_rows(part: str, data: bytes, header: PanoramaUpload) -> None:
    """The PNG's IDAT data holds every row its IHDR declares, no fewer and no more.

    Pillow decodes a zlib stream that ends early (a complete stream of a few rows) without
    complaint and fills the rest of the image with zeros, so the length is counted here.
    """
    pixel_bytes = _PNG_KIND[part][0] // 8 * (3 if part == "color" else 1)
    want = _filtered_bytes(header.width, header.height, pixel_bytes, data[28] == 1)
    inflate = zlib.decompressobj()
    got, at = 0, 8
    while at + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[at : at + 8])
        if kind == b"IDAT":
            try:
                got += len(inflate.decompress(data[at + 8 : at + 8 + length], want + 1 - got))
            except zlib.error as exc:
                raise ProtocolError(f"panorama part {part} is not a valid PNG ({exc})") from None
            if got > want:
                break
        at += 12 + length
    if got != want:
        raise ProtocolError(
            f"panorama part {part} is not a valid PNG (its image data holds {got} bytes "
            f"of the {want} its {header.width} x {header.height} px need)"
        )


def check_panorama_parts(
    header: PanoramaUpload, payloads: dict[str, bytes]
) -> tuple[np.ndarray, np.ndarray]:
    """The upload's parts are complete and match its header; returns its decoded scan.

    Cheap (no image decoding): the server runs it on the event loop, then
    check_panorama_images in a worker thread, both before storing anything.
    """
    if sorted(payloads) != sorted(PANORAMA_PARTS):
        raise ProtocolError(
            f"a panorama needs parts {', '.join(PANORAMA_PARTS)}, not {', '.join(payloads)}"
        )
    for part in _PNG_KIND:
        _check_png_header(part, payloads[part], header)
    return decode_scan(payloads["scan"], z_max_m=header.z_max_m, encoding=header.scan_encoding)


def check_panorama_images(header: PanoramaUpload, payloads: dict[str, bytes]) -> None:
    """Both PNGs decode completely to the header's size and their part's mode.

    Blocking (a full decode, bounded by MAX_PANORAMA_PIXELS through the header).
    """
    for part, modes in _PIL_MODES.items():
        _check_png_header(part, payloads[part], header)
        _check_png_rows(part, payloads[part], header)
        try:
            with Image.open(io.BytesIO(payloads[part]), formats=("PNG",)) as image:
                size, mode = image.size, image.mode
                if size == (header.width, header.height) and mode in modes:
                    image.load()
        except Exception as exc:  # Pillow reports corrupt data with many exception types
            detail = "unreadable" if isinstance(exc, UnidentifiedImageError) else str(exc)
            raise ProtocolError(f"panorama part {part} is not a valid PNG ({detail})") from None
        if size != (header.width, header.height) or mode not in modes:
            raise ProtocolError(f"panorama part {part} decodes to {mode} {size[0]} x {size[1]}")
