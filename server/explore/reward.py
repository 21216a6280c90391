"""The CSQMI reward of panoramas (paper eq. 7) at candidate poses, and its incremental update."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from server.explore.beams import BeamTemplates, beam_templates
from server.explore.csqmi import BeamModel, beam_csqmi_banded
from server.explore.geometry import GridGeometry
from server.explore.grid import incidence_layer
from server.explore.raycast import max_cells_on_segment, traverse_segment
from server.explore.reward_kernels import beam_table, mark_dirty, sum_rows, surface

UNKNOWN_PROBABILITY = 0.5  # what a beam reads outside the grid
TILE_CELLS = 16


def changed_tiles(changed: np.ndarray) -> tuple[np.ndarray, tuple[int, int, np.ndarray]]:
    """The changed cells of a bool (rows, cols) mask grouped by tile, for `mark_dirty`."""
    cells = np.argwhere(changed)
    tile_cols = -(-changed.shape[1] // TILE_CELLS)
    tile_rows = -(-changed.shape[0] // TILE_CELLS)
    key = (cells[:, 0] // TILE_CELLS) * tile_cols + cells[:, 1] // TILE_CELLS
    order = np.argsort(key, kind="stable")
    start = np.searchsorted(key[order], np.arange(tile_rows * tile_cols + 1))
    return np.ascontiguousarray(cells[order]), (TILE_CELLS, tile_cols, start.astype(np.int64))


def beam_crossings(templates: BeamTemplates) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """For every cell offset within the templates' reach: the beams crossing it and where.

    Returns (reach, start, beam, element): offset (dr, dc) owns entries start[o] ..
    start[o + 1] - 1 with o = (dr + reach) * (2 reach + 1) + dc + reach; element is the
    cell's index along that beam.
    """
    t = templates
    reach = template_reach(t)
    width = 2 * reach + 1
    beam = np.repeat(np.arange(t.beam_count), np.diff(t.elem_start))
    element = np.arange(t.elem_start[-1]) - t.elem_start[beam]
    is_cell = element < np.diff(t.elem_start)[beam] - 1  # not the beam's e_0 slot
    offset = (t.cell_dr.astype(np.int64) + reach) * width + t.cell_dc + reach
    beam, element, offset = beam[is_cell], element[is_cell], offset[is_cell]
    order = np.argsort(offset, kind="stable")
    start = np.searchsorted(offset[order], np.arange(width * width + 1))
    return reach, start.astype(np.int64), beam[order], element[order]


def template_reach(templates: BeamTemplates) -> int:
    """Cells a template beam can reach from its pose, in rows or columns."""
    t = templates
    return int(max(np.abs(t.cell_dr).max(initial=0), np.abs(t.cell_dc).max(initial=0)))


def near_ranges(templates: BeamTemplates) -> tuple[np.ndarray, np.ndarray]:
    """Per beam, int64 (K,) each: how many of its first elements are near (mean 0), and the
    element past which its kernel to mean 0 is zero. The kernels sum over these ranges."""
    t = templates
    count = np.diff(t.elem_start)
    beam = np.repeat(np.arange(t.beam_count), count)
    element = np.arange(t.elem_start[-1]) - t.elem_start[beam]
    near_count = np.bincount(beam, weights=t.near, minlength=t.beam_count).astype(np.int64)
    if np.any((t.near > 0) != (element < near_count[beam])):
        raise ValueError("beam templates whose near elements are not each beam's first ones")
    k_end = np.zeros(t.beam_count, dtype=np.int64)
    hit = t.k_near != 0
    np.maximum.at(k_end, beam[hit], element[hit] + 1)
    return near_count, k_end


def padded_occupancy(prob: np.ndarray, pad: int) -> np.ndarray:
    """float32 (L, rows + 2 pad, cols + 2 pad): the grid with unknown cells around it, so no
    beam needs a bounds check (outside the grid a beam reads 0.5)."""
    return np.pad(
        np.asarray(prob, dtype=np.float32),
        ((0, 0), (pad, pad), (pad, pad)),
        constant_values=UNKNOWN_PROBABILITY,
    )


def reward_at_cells(prob: np.ndarray, cells: np.ndarray, templates: BeamTemplates):
    """Panorama rewards (nats) at cell centres, with a bound on their total kernel error.

    prob: float32 (L, rows, cols) occupancy per layer; cells: int (n, 2) of (row, col).
    Returns (rewards, bounds), both float64 (n,).
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    rewards = np.empty(len(cells))
    bounds = np.empty(len(cells))
    if len(cells):
        frame = PaddedFrame(prob.shape, templates)
        occ = padded_occupancy(prob, frame.pad)
        rows, cols = frame.pose_cells(cells)
        surface(
            occ.ravel(),
            frame.plane,
            frame.cols,
            rows,
            cols,
            templates.layers_for(prob.shape[0]),
            frame.template_arrays,
            frame.tols,
            rewards,
            bounds,
        )
    return rewards, bounds


class PaddedFrame:
    """Flat offsets of a template in a grid padded by the templates' reach on every side."""

    def __init__(self, shape: tuple[int, ...], templates: BeamTemplates):
        t = templates
        self.pad = template_reach(t) + 1
        self.rows = shape[-2] + 2 * self.pad
        self.cols = shape[-1] + 2 * self.pad
        self.plane = self.rows * self.cols
        cell_flat = t.cell_dr.astype(np.int64) * self.cols + t.cell_dc
        self.cell_flat = cell_flat
        self.template_arrays = (
            t.elem_start,
            cell_flat,
            *near_ranges(t),
            t.k_near,
            t.band_start,
            t.band_width,
            t.band_k,
            # Scratch per beam: its events, then zeros for the band's widest diagonal.
            t.max_elements + int(t.band_width.max(initial=0)),
        )
        self.tols = np.array([t.model.stop_tol, t.model.kernel_tol])

    def pose_cells(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return cells[:, 0] + self.pad, cells[:, 1] + self.pad


@njit(cache=True)
def _pose_beams(
    prob, gx, gy, res, angles, layer_of_beam, reach_cells, sigma, z_min, z_max, kernel_tol,
    stop_tol, values, bounds,
):  # fmt: skip
    """values[b], bounds[b]: beam b's reward and error bound, by direct traversal."""
    rows, cols = prob.shape[1], prob.shape[2]
    for b in range(angles.shape[0]):
        ex = gx + reach_cells * math.cos(angles[b])
        ey = gy + reach_cells * math.sin(angles[b])
        size = max_cells_on_segment(gx, gy, ex, ey) + 2
        out_r = np.empty(size, dtype=np.int64)
        out_c = np.empty(size, dtype=np.int64)
        n = traverse_segment(gx, gy, ex, ey, -1, -1, out_r, out_c)
        occ = np.empty(n)
        dist = np.empty(n)
        for i in range(n):
            rr, cc = out_r[i], out_c[i]
            inside = 0 <= rr < rows and 0 <= cc < cols
            occ[i] = prob[layer_of_beam[b], rr, cc] if inside else UNKNOWN_PROBABILITY
            dist[i] = res * math.hypot(cc + 0.5 - gx, rr + 0.5 - gy)
        values[b], bounds[b] = beam_csqmi_banded(
            occ, dist, sigma, z_min, z_max, kernel_tol, stop_tol
        )


def pose_beam_rewards(
    prob,
    geometry: GridGeometry,
    x_m: float,
    y_m: float,
    beams: int = 360,
    model: BeamModel | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Each beam's reward (nats) of a panorama at any point, by direct traversal, and its
    error bound; float64 (beams,) each, beam b at angle 2 pi b / beams."""
    model = model or BeamModel()
    angles = 2.0 * math.pi * np.arange(beams) / beams
    g = geometry
    values = np.empty(beams)
    bounds = np.empty(beams)
    _pose_beams(
        prob,
        (x_m - g.origin_x_m) / g.resolution_m,
        (y_m - g.origin_y_m) / g.resolution_m,
        g.resolution_m,
        angles,
        incidence_layer(angles, prob.shape[0]),
        model.z_max_m / g.resolution_m,
        model.sigma_m,
        model.z_min_m,
        model.z_max_m,
        model.kernel_tol,
        model.stop_tol,
        values,
        bounds,
    )
    return values, bounds


def pose_reward(
    prob,
    geometry: GridGeometry,
    x_m: float,
    y_m: float,
    beams: int = 360,
    model: BeamModel | None = None,
) -> tuple[float, float]:
    """Panorama reward (nats) at any point, by direct traversal; (reward, error bound)."""
    values, bounds = pose_beam_rewards(prob, geometry, x_m, y_m, beams, model)
    return sum(values.tolist()), sum(bounds.tolist())  # in beam order, as the kernels sum


class RewardSurface:
    """Rewards cached per cell, and per beam; a map change recomputes only what it can affect.

    A pose's reward is the sum of its beams' values (in beam order), and a beam's value
    depends only on the cells it read before it stopped. So after an update, each changed
    cell within a cached pose's reach is looked up in an index of the beams that cross it,
    and only the beams that read a changed cell are recomputed. The sums are taken in the
    same order as `reward_at_cells`, so the cached rewards equal a full recomputation
    exactly.
    """

    def __init__(self, geometry: GridGeometry, templates: BeamTemplates):
        if not math.isclose(templates.resolution_m, geometry.resolution_m):
            raise ValueError("beam templates and grid have different resolutions")
        self.geometry = geometry
        self.templates = templates
        self.rewards = np.full(geometry.shape, np.nan)
        self._frame = PaddedFrame(geometry.shape, templates)
        self._slot = np.full(geometry.shape, -1, dtype=np.int64)
        beams = templates.beam_count
        self._values = np.empty((0, beams))
        self._reads = np.empty((0, beams), dtype=np.int16)
        self._dirty = np.empty((0, beams), dtype=bool)
        self._cells = np.empty((0, 2), dtype=np.int64)
        self._used = 0
        self._crossings = beam_crossings(templates)

    @classmethod
    def for_grid(cls, geometry: GridGeometry, beams=360, model=None, subset="all"):
        return cls(geometry, beam_templates(beams, geometry.resolution_m, model, subset))

    @property
    def stale_beams(self) -> int:
        """Beams waiting to be recomputed."""
        return int(self._dirty[: self._used].sum())

    @property
    def stale_poses(self) -> int:
        """Cached poses with a beam waiting to be recomputed (their rewards read NaN)."""
        cells = self._cells[: self._used]
        return int(np.isnan(self.rewards[cells[:, 0], cells[:, 1]]).sum())

    @property
    def cache_bytes(self) -> int:
        tables = (self._values, self._reads, self._dirty, self._cells, self._slot)
        return sum(t.nbytes for t in tables)

    def beam_state(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For cached cells (n, 2): (cells each beam read, whether the beam is stale), (n, K)."""
        slots = self._slot[cells[:, 0], cells[:, 1]]
        if (slots < 0).any():
            raise KeyError("beam_state asks for cells that were never evaluated")
        return self._reads[slots].copy(), self._dirty[slots].copy()

    def invalidate(self, changed: np.ndarray) -> int:
        """Forget the beams that read a changed cell (bool (rows, cols)); returns the number of
        cached poses that lost a beam. Poses never evaluated are skipped."""
        if not changed.any() or not self._used:
            return 0
        cells = self._cells[: self._used]
        changed_cells, tiles = changed_tiles(changed)
        newly = np.zeros(self._used, dtype=bool)
        mark_dirty(changed_cells, tiles, cells, self._crossings, self._reads, self._dirty, newly)
        # A cached pose's reward is NaN exactly while one of its beams is stale, so only the
        # poses that just lost a beam change: no pass over the whole beam table.
        self.rewards[cells[newly, 0], cells[newly, 1]] = np.nan
        return self.stale_poses

    def evaluate(self, prob, cells: np.ndarray) -> np.ndarray:
        """Rewards at cells (n, 2), computing only the beams not cached.

        prob: float32 (L, rows, cols), or a function returning it (called only when some
        reward is missing, so a fully cached step does not convert the grid).
        """
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        values = self.rewards[cells[:, 0], cells[:, 1]]
        missing = np.isnan(values)
        if missing.any():
            todo = np.unique(cells[missing], axis=0)
            slots = self._slots_for(todo)
            grid_prob = prob() if callable(prob) else prob
            self._compute_beams(grid_prob, todo, slots)
            fresh = np.empty(len(todo))
            sum_rows(self._values, slots, fresh)
            self.rewards[todo[:, 0], todo[:, 1]] = fresh
            values = self.rewards[cells[:, 0], cells[:, 1]]
        return values

    def _compute_beams(self, grid_prob: np.ndarray, cells: np.ndarray, slots: np.ndarray) -> None:
        """Fill the stale beams of cells (n, 2) into rows `slots` of the beam table."""
        f = self._frame
        rows, cols = f.pose_cells(cells)
        beam_table(
            padded_occupancy(grid_prob, f.pad).ravel(),
            f.plane,
            f.cols,
            rows,
            cols,
            slots,
            self.templates.layers_for(grid_prob.shape[0]),
            f.template_arrays,
            f.tols,
            self._dirty,
            self._values,
            self._reads,
        )

    def _slots_for(self, cells: np.ndarray) -> np.ndarray:
        """Rows of the beam table for cells, adding rows (every beam to do) for new ones."""
        slots = self._slot[cells[:, 0], cells[:, 1]]
        new = slots < 0
        count = int(new.sum())
        if count:
            if self._used + count > len(self._values):
                self._grow(self._used + count)
            slots[new] = np.arange(self._used, self._used + count)
            self._slot[cells[new, 0], cells[new, 1]] = slots[new]
            self._cells[slots[new]] = cells[new]
            self._dirty[slots[new]] = True
            self._used += count
        return slots

    def _grow(self, needed: int) -> None:
        size = max(needed, 2 * len(self._values), 256)
        for name in ("_values", "_reads", "_dirty", "_cells"):
            old = getattr(self, name)
            grown = np.zeros((size, old.shape[1]), dtype=old.dtype)
            grown[: len(old)] = old
            setattr(self, name, grown)
