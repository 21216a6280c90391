"""Beam templates: the cells, means and kernel pairs of K beams cast from a cell centre.

A beam from the centre of cell (r0, c0) at angle theta crosses the cells (r0 + dr, c0 + dc)
for offsets that do not depend on (r0, c0), so the traversal, the means and the kernel
values k = exp(-dmu^2 / 4 sigma^2) are computed once per beam set and reused for every
candidate pose. That is what makes the reward surface cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from server.explore.csqmi import BeamModel, beam_means
from server.explore.grid import incidence_layer
from server.explore.raycast import segment_cells

BEAM_SUBSETS = ("all", "independent")


@dataclass(frozen=True)
class BeamTemplates:
    """K beams from a cell centre, flattened.

    Beam b owns elements elem_start[b] .. elem_start[b+1]-1: its cells near to far, then e_0.
    Per element: cell_dr, cell_dc (int32; 0 for e_0) the cell offsets, mu (float64) the means,
    near (float64 1 or 0) whether mu = 0 (within z_min), k_near (float64) the kernel to mean 0.

    The cells within z_min all share mean 0, so they act as one group and are summed as
    such; every other pair (l, l + 1 + m) of a beam lies on diagonal m of a band:
    band_k[band_start[b] + m * n_b + l] is its kernel (0 outside the window, for near
    elements and past the beam's end), for m < band_width[b] and n_b the beam's element count.
    """

    angles_rad: np.ndarray
    elem_start: np.ndarray
    cell_dr: np.ndarray
    cell_dc: np.ndarray
    mu: np.ndarray
    near: np.ndarray
    k_near: np.ndarray
    band_start: np.ndarray
    band_width: np.ndarray
    band_k: np.ndarray
    max_elements: int
    model: BeamModel
    resolution_m: float

    @property
    def beam_count(self) -> int:
        return int(self.angles_rad.shape[0])

    @property
    def pair_count(self) -> int:
        return int(np.count_nonzero(self.band_k))

    def layers_for(self, layers: int) -> np.ndarray:
        """int64 (K,): the grid layer each beam reads."""
        return incidence_layer(self.angles_rad, layers)

    def beam_cells(self, b: int) -> np.ndarray:
        """int64 (C, 2) of (dr, dc) for beam b."""
        lo, hi = self.elem_start[b], self.elem_start[b + 1] - 1
        return np.stack([self.cell_dr[lo:hi], self.cell_dc[lo:hi]], axis=1).astype(np.int64)


@njit(cache=True, nogil=True)
def _band(mu, near, elem_start, window, inv_4var):
    """Band widths and diagonal-major kernel values of every beam (see BeamTemplates)."""
    n_beams = elem_start.shape[0] - 1
    width = np.zeros(n_beams, dtype=np.int64)
    for b in range(n_beams):
        lo, hi = elem_start[b], elem_start[b + 1]
        for l in range(lo, hi):
            if near[l] > 0:
                continue
            for j in range(l + 1, hi):
                if near[j] == 0 and abs(mu[j] - mu[l]) <= window:
                    width[b] = max(width[b], j - l)
    band_start = np.zeros(n_beams + 1, dtype=np.int64)
    for b in range(n_beams):
        band_start[b + 1] = band_start[b] + width[b] * (elem_start[b + 1] - elem_start[b])
    band_k = np.zeros(band_start[-1], dtype=np.float64)
    for b in range(n_beams):
        lo, hi = elem_start[b], elem_start[b + 1]
        n_b = hi - lo
        for m in range(width[b]):
            for l in range(n_b - m - 1):
                j = l + m + 1
                if near[lo + l] > 0 or near[lo + j] > 0:
                    continue
                dmu = mu[lo + j] - mu[lo + l]
                if abs(dmu) <= window:
                    band_k[band_start[b] + m * n_b + l] = math.exp(-dmu * dmu * inv_4var)
    return band_start, width, band_k


def independent_beams(
    cells_per_beam: list[np.ndarray], model: BeamModel, res: float, max_shared=0.5
):
    """Indices of the paper's "independent" beam subset.

    Rule: walk the beams in angle order and keep one when at most `max_shared` of its cells
    beyond z_min (nearer cells have mean 0 and are shared by every beam) were already
    crossed by a kept beam.
    """
    claimed: set[tuple[int, int]] = set()
    kept = []
    for b, cells in enumerate(cells_per_beam):
        d = res * np.hypot(cells[:, 0], cells[:, 1])
        far = [tuple(rc) for rc in cells[d > model.z_min_m].tolist()]
        if not far:
            continue
        shared = sum(rc in claimed for rc in far)
        if shared <= max_shared * len(far):
            kept.append(b)
            claimed.update(far)
    return np.asarray(kept, dtype=np.int64)


@lru_cache(maxsize=16)
def beam_templates(
    beams: int = 360,
    resolution_m: float = 0.05,
    model: BeamModel | None = None,
    subset: str = "all",
) -> BeamTemplates:
    """Templates for `beams` beams evenly spread on [0, 2 pi), or their independent subset."""
    if beams < 1:
        raise ValueError("a panorama needs at least one beam")
    if subset not in BEAM_SUBSETS:
        raise ValueError(f"unknown beam subset {subset!r}; choose one of {BEAM_SUBSETS}")
    model = model or BeamModel()
    angles = 2.0 * math.pi * np.arange(beams) / beams
    reach = model.z_max_m / resolution_m
    cells = [
        segment_cells(0.5, 0.5, 0.5 + reach * math.cos(a), 0.5 + reach * math.sin(a))
        for a in angles
    ]
    if subset == "independent":
        keep = independent_beams(cells, model, resolution_m)
        angles = angles[keep]
        cells = [cells[b] for b in keep]
    sizes = np.array([len(c) + 1 for c in cells], dtype=np.int64)
    elem_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    cell_dr = np.zeros(elem_start[-1], dtype=np.int32)
    cell_dc = np.zeros(elem_start[-1], dtype=np.int32)
    mu = np.empty(elem_start[-1], dtype=np.float64)
    for b, c in enumerate(cells):
        lo = elem_start[b]
        cell_dr[lo : lo + len(c)] = c[:, 0]
        cell_dc[lo : lo + len(c)] = c[:, 1]
        d = resolution_m * np.hypot(c[:, 0], c[:, 1])
        mu[lo : lo + len(c)] = beam_means(d, model.z_min_m, model.z_max_m)
        mu[lo + len(c)] = model.z_max_m
    inv_4var = 1.0 / (4.0 * model.sigma_m**2)
    near = (mu == 0.0).astype(np.float64)
    k_near = np.where((mu == 0.0) | (mu > model.window_m), 0.0, np.exp(-mu * mu * inv_4var))
    band_start, band_width, band_k = _band(mu, near, elem_start, model.window_m, inv_4var)
    return BeamTemplates(
        angles,
        elem_start,
        cell_dr,
        cell_dc,
        mu,
        near,
        k_near,
        band_start,
        band_width,
        band_k,
        int(sizes.max()),
        model,
        resolution_m,
    )
