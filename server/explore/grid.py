"""The angle-enhanced occupancy grid (paper 2.1, SPEC 1.1): L log-odds layers per cell."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from server.explore.geometry import FREE, OCCUPIED, UNKNOWN, GridGeometry
from server.explore.raycast import traverse_segment

HIT_NUDGE_CELLS = 1e-6
CORNER_TOL_CELLS = 1e-9  # rounding of a line through a cell corner, far above float error

# Per-scan update codes, one per cell and layer.
CODE_NONE = 0
CODE_FREE = -1
CODE_OCCUPIED = 1


@dataclass(frozen=True)
class LogOddsModel:
    """Inverse sensor model and the thresholds of the collapsed view (log-odds, probabilities)."""

    occupied: float = 0.85
    free: float = -0.4
    clamp: float = 5.0
    p_occupied: float = 0.65
    p_free: float = 0.35

    def __post_init__(self) -> None:
        if not (self.occupied > 0 > self.free):
            raise ValueError("log-odds updates need occupied > 0 > free")
        if not self.clamp > 0:
            raise ValueError("the log-odds clamp must be positive")
        if not (0 < self.p_free < 0.5 < self.p_occupied < 1):
            raise ValueError("collapse thresholds need 0 < p_free < 0.5 < p_occupied < 1")


def layer_from_direction(angle_rad, layers: int):
    """Layer whose bin holds the direction; bins of width 2 pi / L centred on k * 2 pi / L."""
    width = 2.0 * math.pi / layers
    wrapped = np.mod(np.asarray(angle_rad, dtype=float) + width / 2.0, 2.0 * math.pi)
    return (np.floor(wrapped / width).astype(np.int64)) % layers


def incidence_layer(beam_angle_rad, layers: int):
    """Layer a beam reads and writes: the direction from which the cell is seen (beam + pi)."""
    return layer_from_direction(np.asarray(beam_angle_rad, dtype=float) + math.pi, layers)


@dataclass(frozen=True)
class GridUpdate:
    """What one panorama (or one scan) does to a grid: update counts per cell and layer.

    free_count, occupied_count: int8 (L, h, w) for the cells [row0, row0 + h) x [col0, col0 + w),
    the square circumscribing the range. Applying adds count * `free` + count * `occupied`
    log-odds and clamps once, so applying it elsewhere (a teammate merging the patch) gives
    exactly what inserting the panorama there gives.
    """

    geometry: GridGeometry
    row0: int
    col0: int
    free_count: np.ndarray
    occupied_count: np.ndarray
    occupied: float
    free: float

    @property
    def layers(self) -> int:
        return int(self.free_count.shape[0])

    @property
    def codes(self) -> np.ndarray:
        """int8 (L, h, w): CODE_OCCUPIED where any occupied update, else CODE_FREE or CODE_NONE."""
        codes = np.where(self.free_count > 0, CODE_FREE, CODE_NONE).astype(np.int8)
        codes[self.occupied_count > 0] = CODE_OCCUPIED
        return codes

    def changed_mask(self) -> np.ndarray:
        """bool (rows, cols): cells whose log-odds this update touches in any layer."""
        mask = np.zeros(self.geometry.shape, dtype=bool)
        h, w = self.free_count.shape[1:]
        touched = np.any((self.free_count != 0) | (self.occupied_count != 0), axis=0)
        mask[self.row0 : self.row0 + h, self.col0 : self.col0 + w] = touched
        return mask


@dataclass(frozen=True)
class PanoramaSensor:
    """How a panorama's planning scan is inserted: as the scans seen while turning.

    The robot turns in place through a full circle; its spoofed laser (the depth stream's
    central row, `fov_deg` wide) keeps scanning during the turn, `scans` times per turn, at
    headings yaw0 + j * 360 / scans. Each such scan is the beams of the panorama's planning
    scan inside its field of view, so one direction is updated by every scan that sees it
    (about scans * fov / 360 times; 17 at the defaults, which saturates the default
    log-odds clamp, as many scans of a static scene do).
    """

    scans: int = 108
    fov_deg: float = 58.0

    def __post_init__(self) -> None:
        if not 1 <= self.scans <= 127 or not 0 < self.fov_deg <= 360:
            raise ValueError("a panorama needs 1..127 scans and a field of view in (0, 360] deg")

    def windows(self, yaw0_rad: float, angles_rad: np.ndarray) -> np.ndarray:
        """bool (scans, K): which beams each scan sees."""
        headings = yaw0_rad + 2.0 * math.pi * np.arange(self.scans) / self.scans
        offset = np.angle(np.exp(1j * (np.asarray(angles_rad)[None, :] - headings[:, None])))
        return np.abs(offset) <= math.radians(self.fov_deg) / 2.0 + 1e-12


@njit(cache=True, nogil=True)
def _window_counts(
    gx,
    gy,
    angles,
    ranges_cells,
    z_max_cells,
    rows,
    cols,
    layer_of_beam,
    windows,
    r0,
    c0,
    free_count,
    occupied_count,
):
    """Add to each cell and layer one count per frame (a scan of the beams its window sees)
    that updates it: occupied in the incidence layer of a hit's end cell, free in every
    layer of a cell a beam crosses; occupied beats free within a frame, and a frame counts a
    cell's layer once.

    Each beam is traced once, and marks the frames that see it (at most 127: two 64-bit
    words) in a set per cell: the frames whose beams crossed it, and per layer those whose
    beams hit it there. A cell's counts are then the sizes of those sets. (A frame at a time
    traced every beam about 17 times, once per frame that sees it.)
    """
    n_layers, h, w = free_count.shape
    crossed = np.zeros((h, w, 2), dtype=np.uint64)
    hits = np.zeros((n_layers, h, w, 2), dtype=np.uint64)
    frames = np.zeros(2, dtype=np.uint64)
    size = int(2 * z_max_cells) + 8
    out_r = np.empty(size, dtype=np.int64)
    out_c = np.empty(size, dtype=np.int64)
    for k in range(angles.shape[0]):
        rng = ranges_cells[k]
        if not (rng > 0.0) or math.isnan(rng):
            continue  # no return, or too close to tell: the beam says nothing
        frames[0] = frames[1] = 0
        for f in range(windows.shape[0]):
            if windows[f, k]:
                frames[f >> 6] |= np.uint64(1) << np.uint64(f & 63)
        if frames[0] == 0 and frames[1] == 0:
            continue
        hit = rng < z_max_cells
        # A hit's end cell is the one just behind the measured surface, and a no-return ends
        # just short of z_max: an end exactly on a cell edge does not depend on rounding.
        length = rng + HIT_NUDGE_CELLS if hit else z_max_cells - HIT_NUDGE_CELLS
        cos_a = math.cos(angles[k])
        sin_a = math.sin(angles[k])
        ex = gx + length * cos_a
        ey = gy + length * sin_a
        n = traverse_segment(gx, gy, ex, ey, rows, cols, out_r, out_c)
        last_in_grid = n > 0 and math.floor(ex) == out_c[n - 1] and math.floor(ey) == out_r[n - 1]
        n_free = n - 1 if (hit and last_in_grid) else n
        # A slanted beam through a cell corner only touches the cells beside it; those stay
        # as they are (the line misses a cell's interior when its centre is half the cell's
        # projected width away). A beam along a grid line keeps the floor convention.
        slanted = abs(cos_a) > 1e-12 and abs(sin_a) > 1e-12
        half_width = 0.5 * (abs(cos_a) + abs(sin_a)) - CORNER_TOL_CELLS if slanted else math.inf
        for i in range(n_free):
            offset = (out_c[i] + 0.5 - gx) * sin_a - (out_r[i] + 0.5 - gy) * cos_a
            if i > 0 and abs(offset) >= half_width:  # the sensor's own cell is always crossed
                continue
            cell = crossed[out_r[i] - r0, out_c[i] - c0]
            cell[0] |= frames[0]
            cell[1] |= frames[1]
        if hit and last_in_grid:
            cell = hits[layer_of_beam[k], out_r[n - 1] - r0, out_c[n - 1] - c0]
            cell[0] |= frames[0]
            cell[1] |= frames[1]
    for layer in range(n_layers):
        for i in range(h):
            for j in range(w):
                hit_0, hit_1 = hits[layer, i, j, 0], hits[layer, i, j, 1]
                free_0, free_1 = crossed[i, j, 0] & ~hit_0, crossed[i, j, 1] & ~hit_1
                occupied_count[layer, i, j] += np.int8(_bit_count(hit_0) + _bit_count(hit_1))
                free_count[layer, i, j] += np.int8(_bit_count(free_0) + _bit_count(free_1))


@njit(cache=True, nogil=True)
def _bit_count(x):
    """The number of set bits of a uint64, by adding neighbouring fields of bits."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return (x * np.uint64(0x0101010101010101)) >> np.uint64(56)


@njit(cache=True, nogil=True)
def _apply_counts(log_odds, free_count, occupied_count, r0, c0, occupied, free, clamp, changed):
    n_layers, h, w = free_count.shape
    for layer in range(n_layers):
        for i in range(h):
            for j in range(w):
                n_free = free_count[layer, i, j]
                n_occ = occupied_count[layer, i, j]
                if n_free == 0 and n_occ == 0:
                    continue
                before = log_odds[layer, r0 + i, c0 + j]
                after = min(clamp, max(-clamp, before + n_occ * occupied + n_free * free))
                if after != before:
                    log_odds[layer, r0 + i, c0 + j] = after
                    changed[r0 + i, c0 + j] = True


@njit(cache=True, nogil=True)
def _collapse(log_odds, occupied, free, out):
    """out[r, c]: OCCUPIED above `occupied`, FREE below `free`, else UNKNOWN, for the
    largest log-odds over the layers; one pass instead of a max and two masks."""
    layers, rows, cols = log_odds.shape
    top = np.empty(cols, dtype=log_odds.dtype)
    for r in range(rows):
        # Row by row and layer by layer, so each loop runs along memory and vectorizes.
        top[:] = log_odds[0, r]
        for k in range(1, layers):
            line = log_odds[k, r]
            for c in range(cols):
                top[c] = max(top[c], line[c])
        for c in range(cols):
            out[r, c] = OCCUPIED if top[c] > occupied else (FREE if top[c] < free else UNKNOWN)


def logistic(log_odds: np.ndarray) -> np.ndarray:
    """float32 p = 1 / (1 + exp(-log_odds)), in one new array: the same float32 operations
    as the expression, without its temporaries (half the time on a willow-sized grid)."""
    out = np.negative(log_odds, dtype=np.float32)
    np.exp(out, out=out)
    out += 1.0
    return np.divide(1.0, out, out=out)


@njit(cache=True, nogil=True)
def _block_leaks(log_odds, occupied, free, prob):
    """On each cell whose largest log-odds is above `occupied` (a known wall), the layers
    below `free` take the probability of its largest layer, in place."""
    layers, rows, cols = log_odds.shape
    top = np.empty(cols, dtype=log_odds.dtype)
    for r in range(rows):
        # The largest layer row by row, along memory (as _collapse); the few wall cells are
        # then patched one by one.
        top[:] = log_odds[0, r]
        for k in range(1, layers):
            line = log_odds[k, r]
            for c in range(cols):
                top[c] = max(top[c], line[c])
        for c in range(cols):
            if top[c] > occupied:
                first = 0
                for k in range(1, layers):
                    if log_odds[k, r, c] > log_odds[first, r, c]:
                        first = k
                for k in range(layers):
                    if log_odds[k, r, c] < free:
                        prob[k, r, c] = prob[first, r, c]


class AngleGrid:
    """An occupancy grid with `layers` log-odds values per cell (4: angle grid, 1: classic).

    log_odds: float32 (L, rows, cols), 0 = unknown. Mutated in place by `apply`.
    """

    def __init__(self, geometry: GridGeometry, layers: int = 4, model: LogOddsModel | None = None):
        if layers < 1:
            raise ValueError(f"a grid needs at least one layer, got {layers}")
        self.geometry = geometry
        self.layers = layers
        self.model = model or LogOddsModel()
        self.log_odds = np.zeros((layers, geometry.rows, geometry.cols), dtype=np.float32)

    def copy(self) -> AngleGrid:
        other = AngleGrid(self.geometry, self.layers, self.model)
        other.log_odds[...] = self.log_odds
        return other

    def probabilities(self) -> np.ndarray:
        """float32 (L, rows, cols): p(occupied) per layer."""
        return logistic(self.log_odds)

    def opaque_probabilities(self) -> np.ndarray:
        """float32 (L, rows, cols): probabilities(), except that on a known wall cell
        (collapsed occupied) a layer reading free takes the cell's largest probability.

        Free updates reach every layer (SPEC 1.1), so a beam that grazed past a wall cell
        leaves it free from that side; a beam predicted from that side would then pass the
        wall and count the never-observable space behind it as information."""
        occupied, free = self._collapse_thresholds()
        probabilities = self.probabilities()
        _block_leaks(self.log_odds, occupied, free, probabilities)
        return probabilities

    def max_probability(self) -> np.ndarray:
        """float32 (rows, cols): p(cell) = max over layers (SPEC 1.1)."""
        return logistic(self.log_odds.max(axis=0))

    def _collapse_thresholds(self):
        """The collapse's occupied and free thresholds in log-odds, in the grid's dtype, as
        numpy compares an array with a Python float."""
        m = self.model
        dtype = self.log_odds.dtype.type
        occupied = dtype(math.log(m.p_occupied / (1.0 - m.p_occupied)))
        free = dtype(math.log(m.p_free / (1.0 - m.p_free)))
        return occupied, free

    def collapsed(self) -> np.ndarray:
        """int8 (rows, cols) of FREE / OCCUPIED / UNKNOWN.

        p = max over layers, thresholded; compared in log-odds (the logistic is monotone).
        """
        occupied, free = self._collapse_thresholds()
        out = np.empty(self.geometry.shape, dtype=np.int8)
        _collapse(self.log_odds, occupied, free, out)
        return out

    def scan_update(
        self, x_m: float, y_m: float, angles_rad, ranges_m, z_max_m: float
    ) -> GridUpdate:
        """The update one scan from (x_m, y_m) makes, without applying it.

        angles_rad, ranges_m: (K,) beam directions in the map frame and measured ranges.
        A range >= z_max_m is a no-return (free up to z_max_m); NaN, 0 or negative ranges
        are skipped. Cells before the end point get the free update in every layer; the end
        cell of a hit gets the occupied update in the layer of its incidence direction.
        """
        windows = np.ones((1, np.size(angles_rad)), dtype=bool)
        return self._update(x_m, y_m, angles_rad, ranges_m, z_max_m, windows)

    def panorama_update(
        self,
        x_m,
        y_m,
        yaw0_rad,
        angles_rad,
        ranges_m,
        z_max_m: float,
        sensor: PanoramaSensor | None = None,
    ) -> GridUpdate:
        """The update of one panorama: the scans of its frames (see PanoramaSensor)."""
        sensor = sensor or PanoramaSensor()
        windows = sensor.windows(yaw0_rad, np.asarray(angles_rad, dtype=float))
        return self._update(x_m, y_m, angles_rad, ranges_m, z_max_m, windows)

    def _update(self, x_m, y_m, angles_rad, ranges_m, z_max_m, windows) -> GridUpdate:
        angles = np.ascontiguousarray(angles_rad, dtype=np.float64)
        ranges = np.ascontiguousarray(ranges_m, dtype=np.float64)
        if angles.shape != ranges.shape or angles.ndim != 1:
            raise ValueError("angles and ranges must be 1-D arrays of the same length")
        if not z_max_m > 0:
            raise ValueError("z_max must be positive")
        g = self.geometry
        gx = (x_m - g.origin_x_m) / g.resolution_m
        gy = (y_m - g.origin_y_m) / g.resolution_m
        half = math.ceil(z_max_m / g.resolution_m) + 1
        row_c, col_c = math.floor(gy), math.floor(gx)
        r0, r1 = max(0, row_c - half), min(g.rows, row_c + half + 1)
        c0, c1 = max(0, col_c - half), min(g.cols, col_c + half + 1)
        shape = (self.layers, max(0, r1 - r0), max(0, c1 - c0))
        free_count = np.zeros(shape, dtype=np.int8)
        occupied_count = np.zeros(shape, dtype=np.int8)
        if free_count.size:
            _window_counts(
                gx,
                gy,
                angles,
                ranges / g.resolution_m,
                z_max_m / g.resolution_m,
                g.rows,
                g.cols,
                incidence_layer(angles, self.layers),
                np.ascontiguousarray(windows),
                r0,
                c0,
                free_count,
                occupied_count,
            )
        return GridUpdate(
            g, r0, c0, free_count, occupied_count, self.model.occupied, self.model.free
        )

    def apply(self, update: GridUpdate) -> np.ndarray:
        """Add an update's log-odds (own panorama or a teammate's patch), clamped once.

        Returns bool (rows, cols): the cells whose log-odds changed in some layer (a cell
        already at the clamp that is seen again does not change).
        """
        if update.geometry != self.geometry:
            raise ValueError("the update was made on a grid with another geometry")
        if update.layers != self.layers:
            raise ValueError(f"the update has {update.layers} layers, the grid {self.layers}")
        changed = np.zeros(self.geometry.shape, dtype=bool)
        _apply_counts(
            self.log_odds,
            update.free_count,
            update.occupied_count,
            update.row0,
            update.col0,
            np.float32(update.occupied),
            np.float32(update.free),
            np.float32(self.model.clamp),
            changed,
        )
        return changed

    def insert_scan(self, x_m, y_m, angles_rad, ranges_m, z_max_m: float) -> GridUpdate:
        """Insert one scan and return the update it made."""
        update = self.scan_update(x_m, y_m, angles_rad, ranges_m, z_max_m)
        self.apply(update)
        return update

    def insert_panorama(self, *args, **kwargs) -> GridUpdate:
        """Insert one panorama's planning scan (panorama_update's arguments) and return its
        update (the robot's next patch)."""
        update = self.panorama_update(*args, **kwargs)
        self.apply(update)
        return update

    def known_free_area_m2(self) -> float:
        return float(np.count_nonzero(self.collapsed() == FREE)) * self.geometry.resolution_m**2
