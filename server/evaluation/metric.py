"""The paper's image-quality metric (3.1, SPEC 1.6): pixels per 10 cm wall segment.

Wall surface: the edges between solid cells and free cells reachable from the starts,
grouped into straight runs along each grid line and cut into 10 cm segments. A run's last
piece is its own segment when at least half a segment long, and is otherwise joined to the
one before it, so no wall is left out at any resolution: pieces are 5-15 cm, and a run
shorter than 5 cm (one cell of a 4 cm map) is one segment. At a resolution that divides
5 cm every piece is 5 or 10 cm. A short piece is judged by its own pixels against the same
20 px, so the threshold is in pixels per segment, not per decimetre. A segment is seen from
a capture when the straight line to its centre crosses no solid cell; its image size is its
angular extent from the capture times W / (2 pi), and a segment's score is the maximum over
the captures that see it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from server.evaluation.visibility import line_is_clear
from server.explore.geometry import GridGeometry

PAPER_WIDTH_PX = 8229
DEFAULT_THRESHOLD_PX = 20.0
SEGMENT_M = 0.1
HISTOGRAM_EDGES_PX = np.array([0, 5, 10, 15, 20, 30, 40, 60, 80, 120, 160, 240, 1e9])


@dataclass(frozen=True)
class WallSegments:
    """n wall segments in the map frame (metres): end points, and the normal into free space."""

    p0: np.ndarray  # (n, 2)
    p1: np.ndarray  # (n, 2)
    normal: np.ndarray  # (n, 2) unit

    def __len__(self) -> int:
        return len(self.p0)

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.p0 + self.p1)

    @property
    def length_m(self) -> np.ndarray:
        return np.hypot(*(self.p1 - self.p0).T)


def _runs(mask_1d: np.ndarray) -> list[tuple[int, int]]:
    padded = np.concatenate([[False], mask_1d, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2], strict=True))


def wall_segments(
    solid: np.ndarray, geometry: GridGeometry, reachable: np.ndarray, segment_m: float = SEGMENT_M
) -> WallSegments:
    """Cut the faces between solid and reachable free cells into segments of segment_m."""
    g = geometry
    res = g.resolution_m
    p0, p1, normal = [], [], []
    # Faces between rows r (below) and r+1 (above), and between cols c (left) and c+1 (right).
    below_free = reachable[:-1, :] & solid[1:, :]  # free below, wall above: normal -y
    above_free = reachable[1:, :] & solid[:-1, :]  # wall below, free above: normal +y
    left_free = reachable[:, :-1] & solid[:, 1:]  # free left, wall right: normal -x
    right_free = reachable[:, 1:] & solid[:, :-1]
    faces = [
        (below_free, True, (0.0, -1.0)),
        (above_free, True, (0.0, 1.0)),
        (left_free, False, (-1.0, 0.0)),
        (right_free, False, (1.0, 0.0)),
    ]
    for mask, horizontal, n in faces:
        lines = mask if horizontal else mask.T
        for line, row in enumerate(lines):
            for start, stop in _runs(row):
                # Boundary coordinate of this grid line and the run's extent along it.
                fixed = (g.origin_y_m if horizontal else g.origin_x_m) + (line + 1) * res
                a0 = (g.origin_x_m if horizontal else g.origin_y_m) + start * res
                a1 = (g.origin_x_m if horizontal else g.origin_y_m) + stop * res
                cuts = np.arange(a0, a1 - 0.5 * segment_m + 1e-9, segment_m)
                if len(cuts) == 0:
                    cuts = np.array([a0])  # a run under half a segment is one segment
                for k, s in enumerate(cuts):
                    e = min(s + segment_m, a1)
                    if k == len(cuts) - 1 and a1 - e > 1e-9:
                        e = a1  # a last piece under half a segment joins this one
                    if horizontal:
                        p0.append((s, fixed))
                        p1.append((e, fixed))
                    else:
                        p0.append((fixed, s))
                        p1.append((fixed, e))
                    normal.append(n)
    as_array = lambda v: np.asarray(v, dtype=np.float64).reshape(-1, 2)  # noqa: E731
    return WallSegments(as_array(p0), as_array(p1), as_array(normal))


@njit(cache=True, nogil=True)
def _facing_pixels(p0, p1, normal, i, sx, sy, px_per_rad, max_range):
    """Segment i's image size from (sx, sy) if no wall were in the way: 0 from behind its face
    or beyond max_range (0: no limit); and the point just off its centre that a line of
    sight must reach, (pixels, cx, cy)."""
    nudge = 1e-4  # metres into free space, so the line ends in the free cell
    cx = 0.5 * (p0[i, 0] + p1[i, 0]) + nudge * normal[i, 0]
    cy = 0.5 * (p0[i, 1] + p1[i, 1]) + nudge * normal[i, 1]
    # Only the face's front side can be imaged.
    if (sx - cx) * normal[i, 0] + (sy - cy) * normal[i, 1] <= 0.0:
        return 0.0, cx, cy
    if max_range > 0.0 and math.hypot(cx - sx, cy - sy) > max_range:
        return 0.0, cx, cy
    a0 = math.atan2(p0[i, 1] - sy, p0[i, 0] - sx)
    a1 = math.atan2(p1[i, 1] - sy, p1[i, 0] - sx)
    return abs(math.atan2(math.sin(a1 - a0), math.cos(a1 - a0))) * px_per_rad, cx, cy


@njit(parallel=True, cache=True, nogil=True)
def _improve(solid, ox, oy, res, p0, p1, normal, captures, px_per_rad, max_range, best):
    """best[i] = max(best[i], segment i's pixels from each capture in captures that sees it)."""
    for i in prange(p0.shape[0]):
        for k in range(captures.shape[0]):
            sx, sy = captures[k, 0], captures[k, 1]
            pixels, cx, cy = _facing_pixels(p0, p1, normal, i, sx, sy, px_per_rad, max_range)
            if pixels <= best[i]:
                continue
            if line_is_clear(
                solid, (sx - ox) / res, (sy - oy) / res, (cx - ox) / res, (cy - oy) / res
            ):
                best[i] = pixels


@njit(parallel=True, cache=True, nogil=True)
def _count_reaching(solid, ox, oy, res, p0, p1, normal, points, px_per_rad, max_range, at, out):
    """out[k] = how many segments a capture at points[k] would image at `at` pixels or more."""
    for k in prange(points.shape[0]):
        sx, sy = points[k, 0], points[k, 1]
        count = 0
        for i in range(p0.shape[0]):
            pixels, cx, cy = _facing_pixels(p0, p1, normal, i, sx, sy, px_per_rad, max_range)
            if pixels >= at and line_is_clear(
                solid, (sx - ox) / res, (sy - oy) / res, (cx - ox) / res, (cy - oy) / res
            ):
                count += 1
        out[k] = count


def segments_reaching(
    solid: np.ndarray,
    geometry: GridGeometry,
    segments: WallSegments,
    points_xy,
    threshold_px: float = DEFAULT_THRESHOLD_PX,
    width_px: int = PAPER_WIDTH_PX,
) -> np.ndarray:
    """int64 (k,): for a capture at each point alone, how many segments it would image at
    threshold_px or more (segment_pixels(..., [point]) >= threshold_px, counted)."""
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(points), dtype=np.int64)
    if len(segments) and len(points):
        g = geometry
        # A 10 cm segment subtends under 0.1 / d radians: beyond this no view reaches the bar.
        reach = SEGMENT_M * width_px / (2.0 * math.pi * threshold_px)
        _count_reaching(
            np.ascontiguousarray(solid, dtype=np.bool_), g.origin_x_m, g.origin_y_m,
            g.resolution_m, segments.p0, segments.p1, segments.normal, points,
            width_px / (2.0 * math.pi), reach, float(threshold_px), out,
        )  # fmt: skip
    return out


def segment_pixels(
    solid: np.ndarray,
    geometry: GridGeometry,
    segments: WallSegments,
    captures_xy,
    width_px: int = PAPER_WIDTH_PX,
    max_range_m: float | None = None,
) -> np.ndarray:
    """float64 (n,): each segment's best image size in pixels, 0 where no capture sees it."""
    captures = np.asarray(captures_xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(segments))
    if len(segments) and len(captures):
        g = geometry
        _improve(
            np.ascontiguousarray(solid, dtype=np.bool_),
            g.origin_x_m,
            g.origin_y_m,
            g.resolution_m,
            segments.p0,
            segments.p1,
            segments.normal,
            captures,
            width_px / (2.0 * math.pi),
            max_range_m or 0.0,
            out,
        )
    return out


def quality_curve(
    solid: np.ndarray,
    geometry: GridGeometry,
    segments: WallSegments,
    captures_xy,
    width_px: int = PAPER_WIDTH_PX,
    threshold_px: float = DEFAULT_THRESHOLD_PX,
    max_range_m: float | None = None,
) -> dict[str, np.ndarray]:
    """The blind-spot shares after each of the first k captures, k = 0..n.

    {"all": float (n + 1,), "seen": float (n + 1,)}: the share of all segments unseen or under
    the threshold, and the share of seen segments under it (NaN while none is seen). Entry k
    equals quality_summary(segment_pixels(..., captures_xy[:k])) (tests check it).
    """
    captures = np.asarray(captures_xy, dtype=np.float64).reshape(-1, 2)
    n = len(segments)
    best = np.zeros(n)
    shares_all = np.ones(len(captures) + 1)
    shares_seen = np.full(len(captures) + 1, np.nan)
    g = geometry
    solid = np.ascontiguousarray(solid, dtype=np.bool_)
    px_per_rad = width_px / (2.0 * math.pi)
    for k in range(1, len(captures) + 1):
        if n:
            _improve(
                solid, g.origin_x_m, g.origin_y_m, g.resolution_m, segments.p0, segments.p1,
                segments.normal, captures[k - 1 : k], px_per_rad, max_range_m or 0.0, best,
            )  # fmt: skip
        seen = best > 0
        low = np.count_nonzero(seen & (best < threshold_px))
        n_seen = np.count_nonzero(seen)
        shares_all[k] = (n - n_seen + low) / n if n else np.nan
        shares_seen[k] = low / n_seen if n_seen else np.nan
    return {"all": shares_all, "seen": shares_seen}


def quality_summary(pixels: np.ndarray, threshold_px: float = DEFAULT_THRESHOLD_PX) -> dict:
    """Shares under the threshold and the histogram of pixels per 10 cm segment."""
    seen = pixels > 0
    n = len(pixels)
    n_seen = int(seen.sum())
    low_seen = int(np.count_nonzero(seen & (pixels < threshold_px)))
    hist, _ = np.histogram(pixels[seen], bins=HISTOGRAM_EDGES_PX)
    return {
        "segments": n,
        "segments_seen": n_seen,
        "threshold_px": threshold_px,
        "share_seen_under_threshold": round(low_seen / n_seen, 4) if n_seen else None,
        "share_all_unseen_or_under": round((n - n_seen + low_seen) / n, 4) if n else None,
        "median_px_seen": round(float(np.median(pixels[seen])), 2) if n_seen else None,
        "histogram_edges_px": HISTOGRAM_EDGES_PX[:-1].tolist(),
        "histogram_counts": hist.tolist(),
    }
