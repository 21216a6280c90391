"""Reading ROS map_server maps (YAML + PGM/PNG), as map_server does."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry

MODES = ("trinary", "scale", "raw")
MAX_MAP_PIXELS = 25_000_000


class MapError(ValueError):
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


def parse_metadata(text: str, source: str = "map YAML") -> MapMetadata:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{source}: not valid YAML ({exc})") from exc
    if not isinstance(doc, dict):
        raise MapError(f"{source}: expected a mapping of map_server fields")
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise MapError(f"{source}: missing required field '{key}'")
    try:
        resolution = float(doc["resolution"])
        origin = tuple(float(v) for v in doc["origin"])
        negate = bool(int(doc.get("negate", 0)))
        occ = float(doc.get("occupied_thresh", 0.65))
        free = float(doc.get("free_thresh", 0.196))
    except (TypeError, ValueError) as exc:
        raise MapError(f"{source}: a numeric field has a bad value ({exc})") from exc
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapError(f"{source}: 'origin' must be three finite numbers [x, y, yaw]")
    if not (math.isfinite(resolution) and resolution > 0):
        raise MapError(f"{source}: 'resolution' must be a positive number, got {resolution}")
    if not 0.0 <= free < occ <= 1.0:
        raise MapError(f"{source}: need 0 <= free_thresh < occupied_thresh <= 1, got {free}, {occ}")
    mode = str(doc.get("mode", "trinary"))
    if mode not in MODES:
        raise MapError(f"{source}: unknown mode '{mode}', expected one of {', '.join(MODES)}")
    return MapMetadata(str(doc["image"]), resolution, origin, negate, occ, free, mode)


def decode_image(data: bytes, source: str = "map image") -> tuple[np.ndarray, np.ndarray | None]:
    """Grey levels uint8 (H, W), image row 0 at the top, and the alpha channel if any."""
    try:
        image = Image.open(io.BytesIO(data))
        if image.width * image.height > MAX_MAP_PIXELS:
            raise MapError(f"{source}: {image.width}x{image.height} is over {MAX_MAP_PIXELS} pixels")
        image.load()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        if isinstance(exc, MapError):
            raise
        raise MapError(f"{source}: not a readable PGM/PNG image ({exc})") from exc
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


def occupancy_from_image(grey: np.ndarray, alpha: np.ndarray | None, meta: MapMetadata) -> np.ndarray:
    """map_server's values (0..100, -1 unknown), image rows as given."""
    value = grey.astype(np.float64)
    p = value / 255.0 if meta.negate else (255.0 - value) / 255.0
    out = np.full(grey.shape, -1, dtype=np.int16)
    if meta.mode == "raw":
        return np.clip(value, -1, 100).astype(np.int8) if alpha is None else _mask_alpha(value, alpha)
    out[p > meta.occupied_thresh] = 100
    out[p < meta.free_thresh] = 0
    if meta.mode == "scale":
        between = (p >= meta.free_thresh) & (p <= meta.occupied_thresh)
        scaled = 99.0 * (p - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh)
        out[between] = np.clip(np.round(scaled[between]), 1, 99)
        if alpha is not None:
            out[alpha < 255] = -1
    return out.astype(np.int8)


def _mask_alpha(value: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    out = np.clip(value, -1, 100).astype(np.int8)
    out[alpha < 255] = -1
    return out


def states_from_occupancy(occupancy: np.ndarray, meta: MapMetadata) -> np.ndarray:
    """Collapse map_server values to FREE / OCCUPIED / UNKNOWN with the YAML thresholds."""
    states = np.full(occupancy.shape, UNKNOWN, dtype=np.int8)
    known = occupancy >= 0
    states[known & (occupancy >= 100 * meta.occupied_thresh)] = OCCUPIED
    states[known & (occupancy <= 100 * meta.free_thresh)] = FREE
    return states


def map_from_bytes(name: str, yaml_text: str, image_bytes: bytes) -> OccupancyMap:
    meta = parse_metadata(yaml_text, f"{name}.yaml")
    grey, alpha = decode_image(image_bytes, meta.image)
    occupancy = np.flipud(occupancy_from_image(grey, alpha, meta)).copy()  # row 0 at the bottom
    rows, cols = occupancy.shape
    geometry = GridGeometry(meta.origin[0], meta.origin[1], meta.resolution_m, rows, cols)
    return OccupancyMap(name, geometry, states_from_occupancy(occupancy, meta), occupancy, meta)


def load_map(yaml_path: str | Path) -> OccupancyMap:
    """Read a map_server YAML and the image it names (relative to the YAML's folder)."""
    path = Path(yaml_path)
    if not path.is_file():
        raise MapError(f"map YAML not found: {path}")
    text = path.read_text()
    meta = parse_metadata(text, str(path))
    image_path = Path(meta.image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    if not image_path.is_file():
        raise MapError(f"{path}: image '{meta.image}' not found at {image_path}")
    return map_from_bytes(path.stem, text, image_path.read_bytes())


def write_map(path_yaml: str | Path, states: np.ndarray, geometry: GridGeometry) -> None:
    """Write a trinary map_server pair: <name>.yaml + <name>.pgm (0 occ, 254 free, 205 unknown)."""
    path = Path(path_yaml)
    grey = np.full(states.shape, 205, dtype=np.uint8)
    grey[states == FREE] = 254
    grey[states == OCCUPIED] = 0
    image_name = path.with_suffix(".pgm").name
    Image.fromarray(np.flipud(grey)).save(path.with_suffix(".pgm"))
    path.write_text(
        f"image: {image_name}\nmode: trinary\nresolution: {geometry.resolution_m}\n"
        f"origin: [{geometry.origin_x_m}, {geometry.origin_y_m}, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
