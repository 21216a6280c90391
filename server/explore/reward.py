"""The CSQMI reward of panoramas (paper eq. 7) at candidate poses, and its incremental update."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from server.explore.beams import BeamTemplates, beam_templates
from server.explore.csqmi import BeamModel, beam_csqmi_banded, csqmi_from_sums, error_bound
from server.explore.geometry import GridGeometry
from server.explore.grid import incidence_layer
from server.explore.raycast import max_cells_on_segment, traverse_segment

UNKNOWN_PROBABILITY = 0.5  # what a beam reads outside the grid


@njit(cache=True)
def _gather(flat, base, lo, n_cells, cell_flat, stop_tol, p, q_upto):
    """Pass 1 for one pose-beam: first-hit masses p and running products of q.

    flat: the padded occupancy grid, raveled; base: the pose's flat index in its layer;
    cell_flat: the template's cell offsets in that flat array. Returns (n, rho, q_prod): n
    events kept (n_cells + 1 when the beam ran to its end; then its e_0 slot is filled).
    """
    rho = 1.0
    q_prod = 1.0
    for i in range(n_cells):
        o = np.float64(flat[base + cell_flat[lo + i]])
        p[i] = o * rho
        q_prod *= o * o + (1.0 - o) * (1.0 - o)
        q_upto[i] = q_prod
        rho *= 1.0 - o
        if rho < stop_tol and rho * rho < stop_tol * q_prod:
            return i + 1, rho, q_prod
    p[n_cells] = rho
    q_upto[n_cells] = q_prod
    return n_cells + 1, rho, q_prod


@njit(cache=True, fastmath={"reassoc", "contract"})
def _beam_value(
    p, q_upto, r, n, n_cells, rho, q_prod, lo, n_elem, near, k_near, band, width, kernel_tol
):
    """Passes 2-3 for one pose-beam: tilted masses, the near group, the band of pairs.

    Returns (I, error bound). band: the beam's diagonals, (width, n_elem) flattened.
    """
    if n == n_cells + 1:
        rho = 0.0
        phi = 0.0
    else:
        phi = rho * rho / q_prod
    for i in range(n):
        r[i] = p[i] * p[i] / q_upto[i]
    a = 0.0
    s = 0.0
    c = 0.0
    p_near = 0.0
    r_near = 0.0
    p_k0 = 0.0
    r_k0 = 0.0
    for i in range(n):
        in_near = near[lo + i]
        far = 1.0 - in_near
        a += r[i]
        p_near += in_near * p[i]
        r_near += in_near * r[i]
        s += far * p[i] * p[i]
        c += far * r[i] * p[i]
        p_k0 += k_near[lo + i] * p[i]
        r_k0 += k_near[lo + i] * r[i]
    # The near group as one event at mean 0, and its kernel to the other cells.
    s += p_near * p_near + 2.0 * p_near * p_k0
    c += r_near * p_near + r_near * p_k0 + p_near * r_k0
    for m in range(width):
        count = n - m - 1
        if count <= 0:
            break
        # Contiguous slices let the diagonal's dot products vectorize.
        k_m = band[m * n_elem : m * n_elem + count]
        p_l = p[:count]
        r_l = r[:count]
        p_j = p[m + 1 : n]
        r_j = r[m + 1 : n]
        s2 = 0.0
        c2 = 0.0
        for l in range(count):
            s2 += k_m[l] * p_l[l] * p_j[l]
            c2 += k_m[l] * (r_l[l] * p_j[l] + p_l[l] * r_j[l])
        s += 2.0 * s2
        c += c2
    return csqmi_from_sums(a, s, c), error_bound(a, s, c, rho, phi, kernel_tol)


@njit(cache=True)
def _pose_beam(flat, base, lo, n_cells, cell_flat, near, k_near, band, width, tols, p, q_upto, r):
    """One pose-beam: (I, error bound, cells read). tols: (stop_tol, kernel_tol)."""
    n, rho, q_prod = _gather(flat, base, lo, n_cells, cell_flat, tols[0], p, q_upto)
    value, err = _beam_value(
        p, q_upto, r, n, n_cells, rho, q_prod, lo, n_cells + 1, near, k_near, band, width, tols[1]
    )
    return value, err, min(n, n_cells)


POSE_BLOCK = 64


@njit(parallel=True, cache=True)
def _surface(flat, plane, cols, pose_rows, pose_cols, beam_layer, t, tols, rewards, bounds):
    """Rewards at poses (rows, cols of the padded grid). Within a block of neighbouring
    poses the beam loop is outermost, so one beam's shifted copies share cache lines.

    t: the template arrays (elem_start, cell_flat, near, k_near, band_start, band_width,
    band_k, max_elements) as packed by `_template_arrays`.
    """
    elem_start, cell_flat, near, k_near, band_start, band_width, band_k, max_elements = t
    n_poses = pose_rows.shape[0]
    n_blocks = (n_poses + POSE_BLOCK - 1) // POSE_BLOCK
    for blk in prange(n_blocks):
        p = np.empty(max_elements)
        q_upto = np.empty(max_elements)
        r = np.empty(max_elements)
        first = blk * POSE_BLOCK
        last = min(n_poses, first + POSE_BLOCK)
        for i in range(first, last):
            rewards[i] = 0.0
            bounds[i] = 0.0
        for b in range(beam_layer.shape[0]):
            lo = elem_start[b]
            n_cells = elem_start[b + 1] - lo - 1
            band = band_k[band_start[b] : band_start[b + 1]]
            for i in range(first, last):
                base = beam_layer[b] * plane + pose_rows[i] * cols + pose_cols[i]
                value, err, _ = _pose_beam(
                    flat, base, lo, n_cells, cell_flat, near, k_near, band, band_width[b],
                    tols, p, q_upto, r,
                )  # fmt: skip
                rewards[i] += value
                bounds[i] += err


@njit(parallel=True, cache=True, nogil=True)
def _beam_table(flat, plane, cols, pose_rows, pose_cols, slots, beam_layer, t, tols, todo,
                values, reads):  # fmt: skip
    """Per-beam values of poses into rows `slots` of (values, reads), only where todo is set
    (todo is cleared as it goes). reads: how many template cells each beam looked at."""
    elem_start, cell_flat, near, k_near, band_start, band_width, band_k, max_elements = t
    n_poses = pose_rows.shape[0]
    n_blocks = (n_poses + POSE_BLOCK - 1) // POSE_BLOCK
    for blk in prange(n_blocks):
        p = np.empty(max_elements)
        q_upto = np.empty(max_elements)
        r = np.empty(max_elements)
        first = blk * POSE_BLOCK
        last = min(n_poses, first + POSE_BLOCK)
        for b in range(beam_layer.shape[0]):
            lo = elem_start[b]
            n_cells = elem_start[b + 1] - lo - 1
            band = band_k[band_start[b] : band_start[b + 1]]
            for i in range(first, last):
                s = slots[i]
                if not todo[s, b]:
                    continue
                base = beam_layer[b] * plane + pose_rows[i] * cols + pose_cols[i]
                value, _, n_read = _pose_beam(
                    flat, base, lo, n_cells, cell_flat, near, k_near, band, band_width[b],
                    tols, p, q_upto, r,
                )  # fmt: skip
                values[s, b] = value
                reads[s, b] = n_read
                todo[s, b] = False


@njit(parallel=True, cache=True, nogil=True)
def _mark_dirty(changed, tiles, cells, crossings, reads, dirty):
    """Flag the beams of cached poses that read a changed cell.

    cells: int64 (n, 2), the cached poses, row i of reads and dirty being pose i.
    changed: int64 (m, 2) changed cells, grouped by square tile; tiles: (tile size, tile
    columns, CSR starts of each tile's cells); crossings: (reach, CSR starts per offset,
    beam, element) listing which template beams cross each cell offset and at which element.
    Per pose only the changed cells within reach are visited, through their tiles.
    """
    size, tile_cols, tile_start = tiles
    reach, cross_start, cross_beam, cross_k = crossings
    width = 2 * reach + 1
    tile_rows = (tile_start.shape[0] - 1) // tile_cols
    for s in prange(cells.shape[0]):
        pr, pc = cells[s, 0], cells[s, 1]
        for tr in range(max(0, (pr - reach) // size), min(tile_rows, (pr + reach) // size + 1)):
            for tc in range(max(0, (pc - reach) // size), min(tile_cols, (pc + reach) // size + 1)):
                key = tr * tile_cols + tc
                for j in range(tile_start[key], tile_start[key + 1]):
                    dr = changed[j, 0] - pr
                    dc = changed[j, 1] - pc
                    if abs(dr) > reach or abs(dc) > reach:
                        continue
                    o = (dr + reach) * width + dc + reach
                    for e in range(cross_start[o], cross_start[o + 1]):
                        b = cross_beam[e]
                        if cross_k[e] < reads[s, b]:
                            dirty[s, b] = True


TILE_CELLS = 16


def changed_tiles(changed: np.ndarray) -> tuple[np.ndarray, tuple[int, int, np.ndarray]]:
    """The changed cells of a bool (rows, cols) mask grouped by tile, for `_mark_dirty`."""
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


@njit(cache=True, nogil=True)
def _sum_rows(values, slots, out):
    """Sums of rows `slots` in beam order, so they equal `_surface`'s running sums exactly."""
    for i in range(slots.shape[0]):
        total = 0.0
        for b in range(values.shape[1]):
            total += values[slots[i], b]
        out[i] = total


def template_reach(templates: BeamTemplates) -> int:
    """Cells a template beam can reach from its pose, in rows or columns."""
    t = templates
    return int(max(np.abs(t.cell_dr).max(initial=0), np.abs(t.cell_dc).max(initial=0)))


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
        _surface(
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
            t.near,
            t.k_near,
            t.band_start,
            t.band_width,
            t.band_k,
            t.max_elements,
        )
        self.tols = np.array([t.model.stop_tol, t.model.kernel_tol])

    def pose_cells(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return cells[:, 0] + self.pad, cells[:, 1] + self.pad


@njit(cache=True)
def _pose_reward(
    prob, gx, gy, res, angles, layer_of_beam, reach_cells, sigma, z_min, z_max, kernel_tol, stop_tol
):
    rows, cols = prob.shape[1], prob.shape[2]
    total = 0.0
    bound = 0.0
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
        value, err = beam_csqmi_banded(occ, dist, sigma, z_min, z_max, kernel_tol, stop_tol)
        total += value
        bound += err
    return total, bound


def pose_reward(
    prob,
    geometry: GridGeometry,
    x_m: float,
    y_m: float,
    beams: int = 360,
    model: BeamModel | None = None,
) -> tuple[float, float]:
    """Panorama reward (nats) at any point, by direct traversal; (reward, error bound)."""
    model = model or BeamModel()
    angles = 2.0 * math.pi * np.arange(beams) / beams
    g = geometry
    return _pose_reward(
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
    )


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
        self.stale_beams = 0
        """Beams waiting to be recomputed, after the last invalidate."""

    @classmethod
    def for_grid(cls, geometry: GridGeometry, beams=360, model=None, subset="all"):
        return cls(geometry, beam_templates(beams, geometry.resolution_m, model, subset))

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
        _mark_dirty(changed_cells, tiles, cells, self._crossings, self._reads, self._dirty)
        dirty = self._dirty[: self._used]
        stale = dirty.any(axis=1)
        self.rewards[cells[stale, 0], cells[stale, 1]] = np.nan
        self.stale_beams = int(dirty.sum())
        return int(stale.sum())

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
            f = self._frame
            rows, cols = f.pose_cells(todo)
            _beam_table(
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
            fresh = np.empty(len(todo))
            _sum_rows(self._values, slots, fresh)
            self.rewards[todo[:, 0], todo[:, 1]] = fresh
            values = self.rewards[cells[:, 0], cells[:, 1]]
        return values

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
