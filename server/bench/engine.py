"""Engine benchmarks: reward surface, CSQMI kernel, incremental update, planner step."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

from server.bench.reference import reference_surface
from server.explore.beams import beam_templates
from server.explore.csqmi import BeamModel, beam_csqmi, beam_csqmi_banded, beam_csqmi_textbook
from server.explore.geometry import GridGeometry
from server.explore.grid import AngleGrid
from server.explore.planners import CsqmiPlanner, PlannerOptions, PlanRequest
from server.explore.reward import PaddedFrame, RewardSurface, padded_occupancy, reward_at_cells
from server.explore.reward_kernels import _pose_beam
from server.robots.lidar import ground_truth_scan
from server.worlds.rosmap import OccupancyMap


@dataclass(frozen=True)
class KnownDisk:
    """SPEC 2.3's scenario: ground truth known within a radius, everything else unknown."""

    geometry: GridGeometry
    prob: np.ndarray  # float32 (4, rows, cols)
    poses: np.ndarray  # int64 (n, 2)


def known_disk(world: OccupancyMap, start_xy, radius_m: float, stride: int) -> KnownDisk:
    g = world.geometry
    rows, cols = np.mgrid[0 : g.rows, 0 : g.cols]
    x, y = g.world_from_cell(rows, cols)
    known = np.hypot(x - start_xy[0], y - start_xy[1]) <= radius_m
    prob = np.full(g.shape, 0.5, dtype=np.float32)
    prob[known & world.free] = 0.1
    prob[known & ~world.free] = 0.9
    on_stride = (rows % stride == 0) & (cols % stride == 0)
    poses = np.argwhere(known & world.free & on_stride)
    return KnownDisk(g, np.repeat(prob[None], 4, axis=0), poses)


def _timed(fn, *args):
    t0 = time.perf_counter()
    result = fn(*args)
    return result, time.perf_counter() - t0


def bench_reward(world, start_xy, radius_m, stride, beams, compare_reference, log) -> dict:
    """Time the full reward surface (after a warm-up); optionally the reference too."""
    scene = known_disk(world, start_xy, radius_m, stride)
    if len(scene.poses) == 0:
        raise ValueError(
            f"no free cell on a stride of {stride} lies within {radius_m:g} m of the start "
            f"({start_xy[0]:g}, {start_xy[1]:g}): nothing to time"
        )
    templates = beam_templates(beams, scene.geometry.resolution_m)
    reward_at_cells(scene.prob, scene.poses[:64], templates)  # warm-up: JIT and caches
    (rewards, _), seconds = _timed(reward_at_cells, scene.prob, scene.poses, templates)
    result = {
        "poses": len(scene.poses),
        "beams_per_pose": beams,
        "seconds": round(seconds, 4),
        "beams_per_second": round(len(scene.poses) * beams / seconds, 1),
        "threads": numba.get_num_threads(),
    }
    if compare_reference:
        model = templates.model
        angles = templates.angles_rad
        args = (
            scene.prob,
            scene.poses[:, 0].copy(),
            scene.poses[:, 1].copy(),
            angles,
            templates.layers_for(4),
            scene.geometry.resolution_m,
            model.sigma_m,
            model.z_min_m,
            model.z_max_m,
        )
        reference_surface(args[0], args[1][:8], args[2][:8], *args[3:])
        ref, ref_seconds = _timed(reference_surface, *args)
        rel = float(np.max(np.abs(ref - rewards) / np.abs(ref)))
        log(
            f"reference (exp per pair in +-8 sigma, no early exit): {ref_seconds:.2f} s; "
            f"fast: {seconds:.2f} s; speed-up {ref_seconds / seconds:.1f}x; "
            f"max relative difference {rel:.2e} (the reference truncates at 8 sigma)"
        )
        result["reference_seconds"] = round(ref_seconds, 4)
    return result


def realistic_beams(world, start_xy, radius_m, count, seed=0):
    """Template beams from random known poses of the SPEC 2.3 scene.

    Returns (beams, scene, samples): beams a list of (occ, dist), samples int64 (count, 3)
    of (row, col, beam index).
    """
    scene = known_disk(world, start_xy, radius_m, 1)
    templates = beam_templates(360, scene.geometry.resolution_m)
    rng = np.random.default_rng(seed)
    rows, cols = scene.geometry.shape
    layers = templates.layers_for(4)
    beams = []
    samples = np.empty((count, 3), dtype=np.int64)
    for k in range(count):
        r0, c0 = scene.poses[rng.integers(len(scene.poses))]
        b = int(rng.integers(360))
        samples[k] = (r0, c0, b)
        cells = templates.beam_cells(b)
        rr, cc = r0 + cells[:, 0], c0 + cells[:, 1]
        inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
        occ = np.full(len(cells), 0.5)
        occ[inside] = scene.prob[layers[b], rr[inside], cc[inside]]
        dist = scene.geometry.resolution_m * np.hypot(cells[:, 0], cells[:, 1])
        beams.append((occ, dist))
    return beams, scene, samples


@njit(cache=True, nogil=True)
def _template_all(flat, plane, cols, samples, pad, layers, t, tols, out):
    elem_start, cell_flat, n_near, k_end, k_near, band_start, band_width, band_k, size = t
    p = np.empty(size)
    r = np.empty(size)
    for k in range(samples.shape[0]):
        r0, c0, b = samples[k, 0] + pad, samples[k, 1] + pad, samples[k, 2]
        lo = elem_start[b]
        n_cells = elem_start[b + 1] - lo - 1
        base = layers[b] * plane + r0 * cols + c0
        band = band_k[band_start[b] : band_start[b + 1]]
        out[k] = _pose_beam(
            flat, base, lo, n_cells, cell_flat, n_near[b], k_end[b], k_near, band,
            band_width[b], tols, p, r,
        )[0]  # fmt: skip


def _time_template(scene, samples, m) -> tuple[np.ndarray, float]:
    t = beam_templates(360, scene.geometry.resolution_m)
    frame = PaddedFrame(scene.prob.shape, t)
    occ = padded_occupancy(scene.prob, frame.pad)
    out = np.empty(len(samples))
    args = (occ.ravel(), frame.plane, frame.cols)
    rest = (frame.pad, t.layers_for(4), frame.template_arrays, np.array([m.stop_tol, m.kernel_tol]))
    _template_all(*args, samples[:2], *rest, out)
    _, seconds = _timed(_template_all, *args, samples, *rest, out)
    return out, seconds


@njit(cache=True, nogil=True)
def _textbook_all(occ, dist, start, sigma, z_min, z_max, out):
    for b in range(start.shape[0] - 1):
        lo, hi = start[b], start[b + 1]
        out[b] = beam_csqmi_textbook(occ[lo:hi], dist[lo:hi], sigma, z_min, z_max)


@njit(cache=True, nogil=True)
def _banded_all(occ, dist, start, sigma, z_min, z_max, kernel_tol, stop_tol, out):
    for b in range(start.shape[0] - 1):
        lo, hi = start[b], start[b + 1]
        out[b] = beam_csqmi_banded(
            occ[lo:hi], dist[lo:hi], sigma, z_min, z_max, kernel_tol, stop_tol
        )[0]


WORTH_NATS = 1e-5  # beams worth less carry no information a planner could use


def _rel(values: np.ndarray, exact: np.ndarray, worth: np.ndarray) -> float:
    return float(np.max(np.abs(values - exact)[worth] / exact[worth]))


def bench_kernel(world, start_xy, radius_m, count, log) -> dict:
    """Fast single-beam kernel vs the textbook O(C^2) double sum on the same beams.

    Both run over the same packed beams inside one numba loop each, so the figures are
    per-beam compute, not Python call overhead.
    """
    m = BeamModel()
    beams, scene, samples = realistic_beams(world, start_xy, radius_m, count)
    occ = np.concatenate([o for o, _ in beams])
    dist = np.concatenate([d for _, d in beams])
    start = np.concatenate([[0], np.cumsum([len(o) for o, _ in beams])]).astype(np.int64)
    args = (m.sigma_m, m.z_min_m, m.z_max_m)
    textbook = np.empty(count)
    fast = np.empty(count)
    _textbook_all(occ, dist, start[:2], *args, textbook)
    _banded_all(occ, dist, start[:2], *args, m.kernel_tol, m.stop_tol, fast)
    _, t_textbook = _timed(_textbook_all, occ, dist, start, *args, textbook)
    _, t_fast = _timed(_banded_all, occ, dist, start, *args, m.kernel_tol, m.stop_tol, fast)
    template, t_template = _time_template(scene, samples, m)
    exact = np.array([beam_csqmi(o, d, *args) for o, d in beams])
    worth = exact > WORTH_NATS
    cells = float(np.mean(np.diff(start)))
    log(
        f"{count} beams, {cells:.0f} cells on average, {np.count_nonzero(~worth)} worth under "
        f"{WORTH_NATS} nats (a wall within z_min; relative error is meaningless there)"
    )
    return {
        "beams": count,
        "mean_cells": round(cells, 1),
        "textbook_us_per_beam": round(t_textbook / count * 1e6, 3),
        "template_us_per_beam": round(t_template / count * 1e6, 3),
        "banded_us_per_beam": round(t_fast / count * 1e6, 3),
        "speedup": round(t_textbook / t_template, 1),
        "speedup_banded": round(t_textbook / t_fast, 1),
        "max_rel_error_template": _rel(template, exact, worth),
        "max_rel_error_banded": _rel(fast, exact, worth),
        "max_abs_error_template": float(np.max(np.abs(template - exact))),
        "max_rel_error_textbook": _rel(textbook, exact, worth),
    }


def exploration_state(world: OccupancyMap, start_xy, panoramas: int, options: PlannerOptions):
    """Grid and planner after a deterministic angle-aware run of `panoramas` panoramas."""
    angles = 2.0 * math.pi * np.arange(options.beams) / options.beams
    z_max = options.model.z_max_m
    grid = AngleGrid(world.geometry, 4)
    planner = CsqmiPlanner(options)
    xy, captures = tuple(start_xy), [tuple(start_xy)]
    for _ in range(panoramas):
        ranges = ground_truth_scan(world.obstacles, world.geometry, *xy, angles, z_max)
        planner.observe(grid.apply(grid.panorama_update(*xy, 0.0, angles, ranges, z_max)))
        decision = planner.plan(PlanRequest(grid, xy, captures=tuple(captures)))
        if decision.goal_xy is None:
            break
        xy = decision.goal_xy
        captures.append(xy)
    return grid, planner, xy, captures, angles


def bench_incremental(world, start_xy, panoramas, options, log) -> dict:
    """One more panorama: apply, invalidate and re-evaluate vs recomputing every candidate;
    the panorama's grid update (its 108 frames' counts, applied) is also timed alone."""
    grid, planner, xy, captures, angles = exploration_state(world, start_xy, panoramas, options)
    z_max = options.model.z_max_m
    ranges = ground_truth_scan(world.obstacles, world.geometry, *xy, angles, z_max)
    request = PlanRequest(grid, xy, captures=tuple(captures))
    t0 = time.perf_counter()
    changed = grid.apply(grid.panorama_update(*xy, 0.0, angles, ranges, z_max))
    update = time.perf_counter() - t0
    planner.observe(changed)  # both reward caches, the collapsed view's included
    invalidated = planner.surface(grid).stale_poses
    stale_beams = planner.surface(grid).stale_beams
    decision = planner.plan(request)
    incremental = time.perf_counter() - t0
    surface = planner.surface(grid)
    cached = surface.rewards.copy()
    fresh = RewardSurface(surface.geometry, surface.templates)
    full_decision, full = _timed(CsqmiPlanner(options, fresh).plan, request)
    known = ~np.isnan(cached)
    same = np.array_equal(fresh.rewards[known], cached[known])
    same_goal = decision.goal_xy == full_decision.goal_xy
    log(
        f"after {len(captures)} panoramas: {decision.candidate_count} candidates, "
        f"{invalidated} with stale beams ({stale_beams} beams recomputed); "
        f"incremental {incremental:.3f} s (the grid update {update:.4f} s), full {full:.3f} s; "
        f"same rewards: {same}, same goal: {same_goal}"
    )
    return {
        "panoramas": len(captures),
        "candidates": decision.candidate_count,
        "recomputed": invalidated,
        "recomputed_beams": stale_beams,
        "incremental_seconds": round(incremental, 4),
        "update_seconds": round(update, 4),
        "full_seconds": round(full, 4),
        "same_rewards": bool(same),
        "same_goal": same_goal,
    }


def bench_planner(world, start_xy, panoramas, options, repeats, log) -> dict:
    """A planning step with every reward cached: candidates, path costs, selection."""
    grid, planner, xy, captures, _ = exploration_state(world, start_xy, panoramas, options)
    request = PlanRequest(grid, xy, captures=tuple(captures))
    planner.plan(request)  # fills the cache
    times = []
    for _ in range(repeats):
        _, seconds = _timed(planner.plan, request)
        times.append(seconds)
    log(f"{repeats} planning steps after {len(captures)} panoramas")
    return {
        "panoramas": len(captures),
        "median_seconds": round(float(np.median(times)), 5),
        "min_seconds": round(float(np.min(times)), 5),
    }
