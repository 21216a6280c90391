"""Reading ROS map_server maps (YAML + PGM/PNG), as map_server does.

The rules, per pixel (image row 0 is the map's top row, so it becomes grid row
rows - 1):
- grey = the mean of the colour channels (alpha excluded); p = (255 - grey) / 255,
  or grey / 255 with ``negate: 1``.
- trinary: p > occupied_thresh -> 100, p < free_thresh -> 0, else -1.
- scale: as trinary, but a grey between the thresholds keeps its level as
  1 + floor(98 * (p - free) / (occupied - free)) (ROS 1 map_server), and a
  pixel that is not fully opaque is -1.
- raw: the grey level itself is the value, 0..100, and above 100 is -1 (as
  Nav2; ROS 1 would wrap 128..255 into negative bytes). negate is ignored.
- The origin's yaw is read and ignored, as most ROS tools do.
- An optional ``starts: [[x, y], ...]`` (metres, map frame) is Vantage's own key, which
  map_server ignores: the world's default robot starts (generated plans write it).
``OccupancyMap.states`` collapses the values (``states_from_occupancy``);
simulated worlds treat everything that is not FREE as solid.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry
from server.worlds.errors import WorldError, without_addresses

MODES = ("trinary", "scale", "raw")
MAX_MAP_PIXELS = 25_000_000
MIN_RESOLUTION_M = 0.001
MAX_RESOLUTION_M = 1.0
"""The map resolutions (metres per pixel) read: a robot's clearance, a poster and a 10 cm wall
segment are cells apart at any of them, and none makes a grid of terabytes."""


class MapError(WorldError):
    """A map file that cannot be read; the message names the file and the problem."""


@dataclass(frozen=True)
class MapMetadata:
    """The YAML fields of a map_server map."""

    image: str
    resolution_m: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"
    starts: tuple[tuple[float, float], ...] = ()
    """Default robot starts (x, y), metres, map frame; empty when the YAML gives none."""


@dataclass(frozen=True)
class OccupancyMap:
    """A map in the grid frame: states int8 (rows, cols) FREE / OCCUPIED / UNKNOWN, row 0 at
    the bottom; occupancy int8 (rows, cols) the map_server value (0..100, -1 unknown)."""

    name: str
    geometry: GridGeometry
    states: np.ndarray
    occupancy: np.ndarray
    metadata: MapMetadata

    @property
    def free(self) -> np.ndarray:
        return self.states == FREE

    @property
    def obstacles(self) -> np.ndarray:
        """Occupied and unknown cells: a simulated world treats both as solid."""
        return self.states != FREE


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """The parser's problem and where, in one line, without its internal source name
    ('in "<unicode string>"')."""
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    if problem is None:
        return " ".join(str(exc).split())
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    context = getattr(exc, "context", None)
    return f"{context + ': ' if context else ''}{problem}{where}"


def parse_metadata(text: str, source: str = "map YAML") -> MapMetadata:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{source}: not valid YAML ({_yaml_problem(exc)})") from exc
    if not isinstance(doc, dict):
        raise MapError(f"{source}: expected a mapping of map_server fields")
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise MapError(f"{source}: missing required field '{key}'")
    resolution = _field(doc, "resolution", float, source)
    origin = _field(doc, "origin", lambda v: tuple(float(x) for x in v), source)
    negate = _field(doc, "negate", lambda v: bool(int(v)), source, default=0)
    occ = _field(doc, "occupied_thresh", float, source, default=0.65)
    free = _field(doc, "free_thresh", float, source, default=0.196)
    if not isinstance(doc["image"], str) or not doc["image"].strip():
        raise MapError(f"{source}: 'image' must name the map's image file")
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapError(f"{source}: 'origin' must be three finite numbers [x, y, yaw]")
    if not (math.isfinite(resolution) and resolution > 0):
        raise MapError(f"{source}: 'resolution' must be a positive number, got {resolution}")
    if not MIN_RESOLUTION_M <= resolution <= MAX_RESOLUTION_M:
        raise MapError(
            f"{source}: 'resolution' {resolution:g} m per pixel is outside "
            f"{MIN_RESOLUTION_M:g}-{MAX_RESOLUTION_M:g} (floor plans are 0.01-0.1)"
        )
    if not 0.0 <= free < occ <= 1.0:
        raise MapError(f"{source}: need 0 <= free_thresh < occupied_thresh <= 1, got {free}, {occ}")
    mode = str(doc.get("mode", "trinary"))
    if mode not in MODES:
        raise MapError(f"{source}: unknown mode '{mode}', expected one of {', '.join(MODES)}")
    starts = _starts(doc.get("starts"), source)
    return MapMetadata(doc["image"].strip(), resolution, origin, negate, occ, free, mode, starts)


def _starts(value, source: str) -> tuple[tuple[float, float], ...]:
    """The optional `starts` key: a list of [x, y] pairs of finite numbers."""
    if value is None:
        return ()
    problem = f"{source}: 'starts' must be a list of [x, y] pairs in metres, got {value!r}"
    if not isinstance(value, list):
        raise MapError(problem)
    try:
        starts = tuple((float(x), float(y)) for x, y in value)
    except (TypeError, ValueError):
        raise MapError(problem) from None
    if not all(math.isfinite(v) for xy in starts for v in xy):
        raise MapError(problem)
    return starts


def _field(doc: dict, key: str, convert, source: str, default=None):
    value = doc.get(key, default)
    try:
        return convert(value)
    except (TypeError, ValueError) as exc:
        raise MapError(f"{source}: field '{key}' has a bad value {value!r} ({exc})") from exc


class MapTooLargeError(MapError):
    """A map image whose declared size is over the cell limit (refused before decoding)."""


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def declared_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) a PNG or Netpbm (PBM/PGM/PPM) header declares, read without decoding;
    None for other formats or an unreadable header (the decoder then says what is wrong)."""
    if data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR" and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if len(data) < 3 or data[:1] != b"P" or data[1:2] not in b"123456":
        return None
    numbers, i, end = [], 2, min(len(data), 4096)
    while len(numbers) < 2 and i < end:
        c = data[i : i + 1]
        if c == b"#":  # a comment runs to the end of its line
            i = data.find(b"\n", i, end)
            i = end if i < 0 else i + 1
        elif c.isspace():
            i += 1
        elif c.isdigit():
            j = i
            while j < end and data[j : j + 1].isdigit():
                j += 1
            numbers.append(int(data[i : min(j, i + 18)]))  # 18 digits: already absurd
            i = j
        else:
            return None
    return (numbers[0], numbers[1]) if len(numbers) == 2 else None


def check_size(width: int, height: int, max_pixels: int, source: str) -> None:
    """MapTooLargeError when width x height is over max_pixels (a pixel is a cell)."""
    if width * height > max_pixels:
        raise MapTooLargeError(
            f"{source}: {width}x{height} pixels is {width * height} cells, over the limit "
            f"of {max_pixels} cells"
        )


def decode_image(
    data: bytes, source: str = "map image", max_pixels: int = MAX_MAP_PIXELS
) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey levels uint8 (H, W), image row 0 at the top, and the alpha channel if any.

    An image over max_pixels is refused from its header, before any pixel is decoded.
    """
    if (size := declared_size(data)) is not None:
        check_size(*size, max_pixels, source)
    try:
        image = Image.open(io.BytesIO(data))
        check_size(image.width, image.height, max_pixels, source)
        image.load()
    except MapError:
        raise
    except Image.DecompressionBombError as exc:  # Pillow's own, larger limit
        raise MapTooLargeError(f"{source}: {exc}") from exc
    except UnidentifiedImageError:
        raise MapError(f"{source}: not a PGM or PNG image (its first bytes are neither)") from None
    except (OSError, SyntaxError, ValueError) as exc:
        detail = without_addresses(str(exc))
        raise MapError(f"{source}: not a readable PGM/PNG image ({detail})") from exc
    alpha = None
    if image.mode in ("I", "I;16", "I;16B", "F"):
        raise MapError(f"{source}: 16-bit and float images are not supported; save it as 8-bit")
    if image.mode in ("RGBA", "LA", "PA") or "transparency" in image.info:
        rgba = image.convert("RGBA")
        alpha = np.asarray(rgba)[:, :, 3]
    if image.mode in ("L", "1", "P", "LA", "PA"):
        grey = np.asarray(image.convert("L"), dtype=np.float64)
    else:
        # map_server averages the colour channels.
        grey = np.asarray(image.convert("RGB"), dtype=np.float64).mean(axis=2)
    return np.round(grey).astype(np.uint8), alpha


def occupancy_from_image(
    grey: np.ndarray, alpha: np.ndarray | None, meta: MapMetadata
) -> np.ndarray:
    """map_server's cell values (0..100, -1 unknown) int8, image rows as given (see module doc)."""
    value = grey.astype(np.float64)
    if meta.mode == "raw":
        raw = np.full(grey.shape, -1, dtype=np.int8)
        in_range = value <= 100
        raw[in_range] = value[in_range].astype(np.int8)
        return raw
    p = value / 255.0 if meta.negate else (255.0 - value) / 255.0
    out = np.full(grey.shape, -1, dtype=np.int8)
    out[p > meta.occupied_thresh] = 100
    out[p < meta.free_thresh] = 0
    if meta.mode == "scale":
        between = (p >= meta.free_thresh) & (p <= meta.occupied_thresh)
        ratio = (p - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh)
        # ROS 1 map_server: 1 + 98 * ratio, truncated into the signed byte.
        out[between] = np.clip(1 + np.floor(98.0 * ratio[between]), 1, 99).astype(np.int8)
        if alpha is not None:
            out[alpha < 255] = -1
    return out


def states_from_occupancy(occupancy: np.ndarray, meta: MapMetadata) -> np.ndarray:
    """FREE / OCCUPIED / UNKNOWN int8 from map_server's values.

    0 is FREE, 100 OCCUPIED, -1 UNKNOWN. The values in between are a
    scale-mode grey (by construction between the thresholds: UNKNOWN, not
    free space) or a raw-mode percentage, read against the YAML's thresholds.
    """
    states = np.full(occupancy.shape, UNKNOWN, dtype=np.int8)
    states[occupancy == 0] = FREE
    states[occupancy == 100] = OCCUPIED
    if meta.mode == "raw":
        middle = (occupancy > 0) & (occupancy < 100)
        p = occupancy.astype(np.float64) / 100.0
        states[middle & (p > meta.occupied_thresh)] = OCCUPIED
        states[middle & (p < meta.free_thresh)] = FREE
    return states


def map_from_bytes(
    name: str, yaml_text: str, image_bytes: bytes, *, max_cells: int = MAX_MAP_PIXELS
) -> OccupancyMap:
    """The map of a YAML text and its image's bytes; MapTooLargeError over max_cells."""
    meta = parse_metadata(yaml_text, f"{name}.yaml")
    grey, alpha = decode_image(image_bytes, meta.image, max_cells)
    occupancy = np.flipud(occupancy_from_image(grey, alpha, meta)).copy()  # row 0 at the bottom
    rows, cols = occupancy.shape
    geometry = GridGeometry(meta.origin[0], meta.origin[1], meta.resolution_m, rows, cols)
    return OccupancyMap(name, geometry, states_from_occupancy(occupancy, meta), occupancy, meta)


def load_map(yaml_path: str | Path) -> OccupancyMap:
    """Read a map_server YAML and the image it names (relative to the YAML's folder)."""
    path = Path(yaml_path)
    if not path.is_file():
        raise MapError(f"map YAML not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at {exc.start}); "
            "give the map's YAML, not its image"
        ) from None
    meta = parse_metadata(text, str(path))
    image_path = Path(meta.image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    if not image_path.is_file():
        raise MapError(f"{path}: image '{meta.image}' not found at {image_path}")
    return map_from_bytes(path.stem, text, image_path.read_bytes())


def write_map(
    path_yaml: str | Path, states: np.ndarray, geometry: GridGeometry, *, starts=()
) -> None:
    """Write a trinary map_server pair: <name>.yaml + <name>.pgm (0 occ, 254 free, 205 unknown),
    with a `starts` key when starts ((x, y) pairs, metres) are given."""
    path = Path(path_yaml)
    if states.shape != geometry.shape:
        raise ValueError(f"states {states.shape} do not match the geometry's {geometry.shape}")
    grey = np.full(states.shape, 205, dtype=np.uint8)
    grey[states == FREE] = 254
    grey[states == OCCUPIED] = 0
    image_name = path.with_suffix(".pgm").name
    Image.fromarray(np.flipud(grey)).save(path.with_suffix(".pgm"))
    path.write_text(
        f"image: {image_name}\nmode: trinary\nresolution: {geometry.resolution_m}\n"
        f"origin: [{geometry.origin_x_m}, {geometry.origin_y_m}, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n" + _starts_line(starts)
    )


def _starts_line(starts) -> str:
    if not len(starts):
        return ""
    pairs = ", ".join(f"[{float(x)!r}, {float(y)!r}]" for x, y in starts)
    return f"starts: [{pairs}]\n"
