"""The numba kernels of the reward surface: one pose-beam's CSQMI read through a beam
template, whole surfaces, per-beam tables, and flagging the beams a map change reaches."""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types, uint64
from numba.core import cgutils
from numba.extending import intrinsic

from server.explore.csqmi import csqmi_from_sums, error_bound


@njit(cache=True)
def gather(flat, base, lo, n_cells, cell_flat, stop_tol, p, r):
    """Pass 1 for one pose-beam: first-hit masses p and tilted masses r = p^2 / q_upto.

    flat: the padded occupancy grid, raveled; base: the pose's flat index in its layer;
    cell_flat: the template's cell offsets in that flat array. Returns (n, rho, q_prod): n
    events kept (n_cells + 1 when the beam ran to its end; then its e_0 slot is filled).
    The division is off the loop's chain of products, so it overlaps with it.
    """
    rho = 1.0
    q_prod = 1.0
    # Unsigned indices: every index here is >= 0, and numba then skips the wraparound
    # of negative ones, a fifth of this loop's time.
    for i in range(uint64(n_cells)):
        o = np.float64(flat[uint64(base + cell_flat[uint64(lo) + i])])
        mass = o * rho
        q_prod *= o * o + (1.0 - o) * (1.0 - o)
        p[i] = mass
        r[i] = mass * mass / q_prod
        rho *= 1.0 - o
        # Nested, not `and`: the second test's products are then skipped until rho is small.
        if rho < stop_tol:  # noqa: SIM102
            if rho * rho < stop_tol * q_prod:
                return int(i) + 1, rho, q_prod
    p[n_cells] = rho
    r[n_cells] = rho * rho / q_prod
    return n_cells + 1, rho, q_prod


FAST_SUMS = {"reassoc", "contract"}


def _band_pass(width: int):
    """A pass over `width` neighbouring diagonals of a beam's band, width a compile-time
    constant: the loop over diagonals unrolls, and the loop over elements l vectorizes with
    each diagonal's k p and k r accumulated in registers (u, v) rather than one product per
    pair. Returns (sum k p_l p_j, sum k (r_l p_j + p_l r_j)) over the pass's pairs (l, j).

    Each width gets a name of its own before it is compiled. numba names a compiled
    function's symbol by its qualified name and a counter of the process that compiled it,
    so two widths compiled in two processes (a test suite's workers, a benchmark's) can
    share a symbol; `band_sums`, which calls several widths, then links one of them in the
    other's place and reads past the band (a fresh-clone run on three workers caught it:
    width 4 ran another width's code). The name also gives each width its own cache index.
    """

    def band_pass(p, r, band, n_elem, near, n, m0):
        s2 = 0.0
        c2 = 0.0
        # Unsigned indices: numba then skips the wraparound of negative ones, which would
        # turn these loads into gathers.
        stride = uint64(n_elem)
        first = uint64(m0)
        shift = first + uint64(1)
        for l in range(uint64(near), uint64(n)):
            u = 0.0
            v = 0.0
            for m in range(uint64(width)):
                k = band[(first + m) * stride + l]
                u += k * p[l + m + shift]
                v += k * r[l + m + shift]
            s2 += p[l] * u
            c2 += r[l] * u + p[l] * v
        return s2, c2

    band_pass.__name__ = band_pass.__qualname__ = f"band_pass_{width}"
    return njit(cache=True, fastmath=FAST_SUMS)(band_pass)


_BAND_8, _BAND_4, _BAND_2, _BAND_1 = (_band_pass(w) for w in (8, 4, 2, 1))
# The widths the default beam model gives (7-11 diagonals), each in a single pass: one walk
# over a beam's elements instead of two or three.
_BAND_7, _BAND_9, _BAND_10, _BAND_11 = (_band_pass(w) for w in (7, 9, 10, 11))


@njit(cache=True, fastmath=FAST_SUMS)
def band_sums(p, r, band, n_elem, near, n, width):
    """The band's pairs (l, l + 1 + m), near <= l < n, m < width: (sum k p_l p_j,
    sum k (r_l p_j + p_l r_j)). p and r must be zero from n to n + width - 1: every diagonal
    then runs over the same elements, and a pair past the beam's last event adds 0.

    Widths 7, 9, 10 and 11 go in one unrolled pass; any other width in passes of 8, 4, 2
    and 1.
    """
    if width == 9:
        return _BAND_9(p, r, band, n_elem, near, n, 0)
    if width == 10:
        return _BAND_10(p, r, band, n_elem, near, n, 0)
    if width == 11:
        return _BAND_11(p, r, band, n_elem, near, n, 0)
    if width == 7:
        return _BAND_7(p, r, band, n_elem, near, n, 0)
    s2 = 0.0
    c2 = 0.0
    m0 = 0
    while width - m0 >= 8:
        s_m, c_m = _BAND_8(p, r, band, n_elem, near, n, m0)
        s2, c2, m0 = s2 + s_m, c2 + c_m, m0 + 8
    if width - m0 >= 4:
        s_m, c_m = _BAND_4(p, r, band, n_elem, near, n, m0)
        s2, c2, m0 = s2 + s_m, c2 + c_m, m0 + 4
    if width - m0 >= 2:
        s_m, c_m = _BAND_2(p, r, band, n_elem, near, n, m0)
        s2, c2, m0 = s2 + s_m, c2 + c_m, m0 + 2
    if width - m0 >= 1:
        s_m, c_m = _BAND_1(p, r, band, n_elem, near, n, m0)
        s2, c2 = s2 + s_m, c2 + c_m
    return s2, c2


@njit(cache=True, fastmath=FAST_SUMS)
def beam_value(p, r, n, n_cells, rho, q_prod, lo, n_elem, n_near, k_end, k_near, band, width,
               kernel_tol):  # fmt: skip
    """Passes 2-3 for one pose-beam: the near group, the far events, the band of pairs.

    The near elements (mean 0) are the beam's first n_near; the kernel to mean 0 is zero
    past element k_end and within the near group, and so is the band. So every sum runs over
    one contiguous range with no masks, which lets it vectorize.
    Returns (I, error bound). band: the beam's diagonals, (width, n_elem) flattened.
    p, r: length >= n + width; their entries from n on are overwritten with zeros.
    """
    if n == n_cells + 1:
        rho = 0.0
        phi = 0.0
    else:
        phi = rho * rho / q_prod
    near = min(n, n_near)
    for i in range(uint64(n), uint64(n + width)):
        p[i] = 0.0
        r[i] = 0.0
    a = 0.0
    p_near = 0.0
    r_near = 0.0
    for i in range(uint64(near)):  # unsigned: no wraparound of negative indices
        p_near += p[i]
        r_near += r[i]
    a += r_near
    s = 0.0
    c = 0.0
    for i in range(uint64(near), uint64(n)):
        a += r[i]
        s += p[i] * p[i]
        c += r[i] * p[i]
    p_k0 = 0.0
    r_k0 = 0.0
    for i in range(uint64(near), uint64(min(n, k_end))):
        p_k0 += k_near[uint64(lo) + i] * p[i]
        r_k0 += k_near[uint64(lo) + i] * r[i]
    # The near group as one event at mean 0, and its kernel to the other cells.
    s += p_near * p_near + 2.0 * p_near * p_k0
    c += r_near * p_near + r_near * p_k0 + p_near * r_k0
    s2, c2 = band_sums(p, r, band, n_elem, near, n, width)
    s += 2.0 * s2
    c += c2
    return csqmi_from_sums(a, s, c), error_bound(a, s, c, rho, phi, kernel_tol)


@njit(cache=True)
def _pose_beam(flat, base, lo, n_cells, cell_flat, n_near, k_end, k_near, band, width, tols,
               p, r):  # fmt: skip
    """One pose-beam: (I, error bound, cells read). tols: (stop_tol, kernel_tol)."""
    n, rho, q_prod = gather(flat, base, lo, n_cells, cell_flat, tols[0], p, r)
    value, err = beam_value(
        p, r, n, n_cells, rho, q_prod, lo, n_cells + 1, n_near, k_end, k_near, band, width,
        tols[1],
    )  # fmt: skip
    return value, err, min(n, n_cells)


POSE_BLOCK = 64
# The parallel loops run this many workers, each taking blocks from one queue until it is
# empty; a thread runs its share of workers one after another, so any thread count up to
# this one is used in full. (A worker per thread would need the count inside the kernel,
# which numba cannot then cache.)
WORKERS = 64


@intrinsic
def _take_ticket(typingctx, counter):
    """Atomically counter[0] += 1, returning the old value: the next block to work on."""
    sig = types.int64(counter)

    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(
            context, builder, signature.args[0], array, [context.get_constant(types.intp, 0)]
        )
        return builder.atomic_rmw("add", ptr, context.get_constant(types.int64, 1), "monotonic")

    return sig, codegen


@njit(cache=True)
def _pose_block(blk, n_poses):
    """Block blk of neighbouring poses: (first, last + 1)."""
    first = blk * POSE_BLOCK
    return first, min(n_poses, first + POSE_BLOCK)


@njit(cache=True)
def _surface_block(first, last, flat, plane, cols, pose_rows, pose_cols, beam_layer, t, tols,
                   rewards, bounds, p, r):  # fmt: skip
    """`surface` for poses first .. last - 1: the beam loop outermost, so one beam's shifted
    copies share cache lines."""
    elem_start, cell_flat, n_near, k_end, k_near, band_start, band_width, band_k, _ = t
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
                flat, base, lo, n_cells, cell_flat, n_near[b], k_end[b], k_near, band,
                band_width[b], tols, p, r,
            )  # fmt: skip
            rewards[i] += value
            bounds[i] += err


@njit(parallel=True, cache=True)
def surface(flat, plane, cols, pose_rows, pose_cols, beam_layer, t, tols, rewards, bounds):
    """Rewards at poses (rows, cols of the padded grid), in blocks of neighbouring poses.

    t: the template arrays (elem_start, cell_flat, near_count, k_end, k_near, band_start,
    band_width, band_k, scratch length) as packed by `PaddedFrame`.
    Each thread takes the next block as it finishes one (prange alone splits the blocks
    evenly up front): poses by walls stop early, poses in open space read whole beams, and
    a core shared with other work would otherwise hold the whole surface up.
    """
    n_poses = pose_rows.shape[0]
    n_blocks = (n_poses + POSE_BLOCK - 1) // POSE_BLOCK
    counter = np.zeros(1, dtype=np.int64)
    for _ in prange(WORKERS):
        blk = _take_ticket(counter)
        if blk >= n_blocks:
            continue  # a worker with nothing left allocates nothing
        p = np.empty(t[-1])
        r = np.empty(t[-1])
        while blk < n_blocks:
            first, last = _pose_block(blk, n_poses)
            _surface_block(
                first, last, flat, plane, cols, pose_rows, pose_cols, beam_layer, t, tols,
                rewards, bounds, p, r,
            )  # fmt: skip
            blk = _take_ticket(counter)


@njit(cache=True, nogil=True)
def _table_block(first, last, flat, plane, cols, pose_rows, pose_cols, slots, beam_layer, t,
                 tols, todo, values, reads, p, r):  # fmt: skip
    """`beam_table` for poses first .. last - 1."""
    elem_start, cell_flat, n_near, k_end, k_near, band_start, band_width, band_k, _ = t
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
                flat, base, lo, n_cells, cell_flat, n_near[b], k_end[b], k_near, band,
                band_width[b], tols, p, r,
            )  # fmt: skip
            values[s, b] = value
            reads[s, b] = n_read
            todo[s, b] = False


@njit(parallel=True, cache=True, nogil=True)
def beam_table(flat, plane, cols, pose_rows, pose_cols, slots, beam_layer, t, tols, todo,
               values, reads):  # fmt: skip
    """Per-beam values of poses into rows `slots` of (values, reads), only where todo is set
    (todo is cleared as it goes). reads: how many template cells each beam looked at.
    Blocks go to threads as they finish, as in `surface`."""
    n_poses = pose_rows.shape[0]
    n_blocks = (n_poses + POSE_BLOCK - 1) // POSE_BLOCK
    counter = np.zeros(1, dtype=np.int64)
    for _ in prange(WORKERS):
        blk = _take_ticket(counter)
        if blk >= n_blocks:
            continue
        p = np.empty(t[-1])
        r = np.empty(t[-1])
        while blk < n_blocks:
            first, last = _pose_block(blk, n_poses)
            _table_block(
                first, last, flat, plane, cols, pose_rows, pose_cols, slots, beam_layer, t,
                tols, todo, values, reads, p, r,
            )  # fmt: skip
            blk = _take_ticket(counter)


@njit(cache=True, nogil=True)
def sum_rows(values, slots, out):
    """Sums of rows `slots` in beam order, so they equal `surface`'s running sums exactly."""
    for i in range(slots.shape[0]):
        total = 0.0
        for b in range(values.shape[1]):
            total += values[slots[i], b]
        out[i] = total


@njit(parallel=True, cache=True, nogil=True)
def mark_dirty(changed, tiles, cells, crossings, reads, dirty, newly):
    """Flag the beams of cached poses that read a changed cell; newly[i]: pose i had a beam
    flagged that was not already.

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
                        if cross_k[e] < reads[s, b] and not dirty[s, b]:
                            dirty[s, b] = True
                            newly[s] = True
