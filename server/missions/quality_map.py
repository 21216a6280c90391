"""The live image-quality map: the best pixel density any panorama has given each known wall.

The paper's metric (SPEC 1.6, server/evaluation/metric.py) scores ground-truth walls after
a mission. This is the same geometry on what the team knows while it runs: the walls are
the faces between the team grid's occupied cells and its known free cells reachable from
the capture points, cut into the metric's 10 cm segments; a segment is seen from a capture
when the line to its centre crosses no known-occupied cell, and its image size is its
angular extent times W / (2 pi), W the paper's 8229 px. Nothing here reads ground truth.

The map is recomputed whole when a panorama arrives (the walls themselves change as the map
grows, so an old segment's score cannot simply be kept); the metric's kernel scores
office's 150 panoramas in well under a second. Results are cached per mission and panorama
count.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from server.evaluation.metric import (
    DEFAULT_THRESHOLD_PX,
    PAPER_WIDTH_PX,
    WallSegments,
    quality_summary,
    segment_pixels,
    segments_reaching,
    wall_segments,
)
from server.evaluation.visibility import reachable_from_any
from server.explore.geometry import FREE, OCCUPIED, GridGeometry
from server.explore.grid import AngleGrid
from server.missions import images

SIDE_NORMALS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
"""The outward normal of the face each angle layer sees: east, north, west, south."""
FULL_SEGMENT_M = 0.09
"""A known wall segment at least this long is a full 10 cm one, not a run's end or a
slanted wall's one-cell step (PlannerOptions.refine_full_share reads only these)."""
UNSEEN_RGB = (150, 150, 150)
LOW_RGB = (220, 40, 40)
GOOD_RGB = (40, 170, 70)
"""Wall cells: no panorama sees them (grey), best image under the threshold (red), at or
over it (green)."""


@dataclass(frozen=True)
class QualityMap:
    """Best pixels per 10 cm of known wall after `panoramas` panoramas.

    cell_px: float (rows, cols), the best segment on each wall cell (0 unseen, NaN where the
    cell is no known wall); summary: metric.quality_summary of the segments.
    """

    mission_id: int
    panoramas: int
    geometry: GridGeometry
    states: np.ndarray  # int8 (rows, cols) collapsed team grid
    cell_px: np.ndarray  # float64 (rows, cols)
    segment_px: np.ndarray  # float64 (n,)
    summary: dict
    threshold_px: float = DEFAULT_THRESHOLD_PX

    def public(self) -> dict:
        """The summary the console shows: shares of known wall under the threshold."""
        s = self.summary
        return {
            "mission_id": self.mission_id,
            "panoramas": self.panoramas,
            "threshold_px": self.threshold_px,
            "wall_segments": s["segments"],
            "segments_seen": s["segments_seen"],
            "share_seen_under_threshold": s["share_seen_under_threshold"],
            "share_all_unseen_or_under": s["share_all_unseen_or_under"],
            "median_px_seen": s["median_px_seen"],
        }


def seen_sides(grid: AngleGrid) -> np.ndarray:
    """bool (4, rows, cols): occupied cells seen from the east, north, west, south.

    A side counts as seen when its layer's own probability is above the collapse's
    occupied threshold (SPEC 1.1).
    """
    if grid.layers != 4:
        raise ValueError("seen sides need the 4-layer angle grid")
    threshold = math.log(grid.model.p_occupied / (1.0 - grid.model.p_occupied))
    occupied = grid.collapsed() == OCCUPIED
    return occupied[None] & (grid.log_odds > threshold)


def reachable_known_free(states: np.ndarray, geometry: GridGeometry, captures_xy) -> np.ndarray:
    """bool (rows, cols): the known free cells connected (8-way) to a capture point."""
    return reachable_from_any(states != FREE, geometry, captures_xy)


def known_wall_segments(grid: AngleGrid, reachable: np.ndarray) -> WallSegments:
    """The metric's 10 cm segments on the faces of known walls that were seen from their side.

    A face counts when the wall cell's angle layer for the face's direction is occupied: the
    robots have seen that wall from that side. Without this, the staircase of cells a wall
    seen at a slant leaves in the grid would add faces across the wall, seen edge-on (under
    20 px) by construction: on office they were half the explored map's low segments.
    """
    g = grid.geometry
    sides = seen_sides(grid)
    parts = []
    for side, normal in enumerate(SIDE_NORMALS):
        # Only the free cells in front of this side's walls: the metric's cutter then walks
        # few other faces (4 full passes took office 0.44 s, most of the live map's time).
        dc, dr = int(normal[0]), int(normal[1])
        front = np.zeros_like(reachable)
        rows, cols = reachable.shape
        front[max(dr, 0) : rows + min(dr, 0), max(dc, 0) : cols + min(dc, 0)] = sides[side][
            max(-dr, 0) : rows + min(-dr, 0), max(-dc, 0) : cols + min(-dc, 0)
        ]
        segments = wall_segments(sides[side], g, reachable & front)
        keep = np.all(segments.normal == normal, axis=1)
        parts.append((segments.p0[keep], segments.p1[keep], segments.normal[keep]))
    return WallSegments(*(np.concatenate([p[i] for p in parts]) for i in range(3)))


def segment_cells(segments: WallSegments, geometry: GridGeometry) -> tuple:
    """(rows, cols, segment index) of the wall cells each segment lies on: a 10 cm segment
    covers two 5 cm cells, half a cell behind its face."""
    res = geometry.resolution_m
    counts = np.maximum(1, np.round(segments.length_m / res).astype(np.int64))
    index = np.repeat(np.arange(len(segments)), counts)
    k = np.concatenate([np.arange(n) for n in counts]) + 0.5
    along = (segments.p1 - segments.p0)[index] / counts[index, None]
    points = segments.p0[index] + along * k[:, None] - segments.normal[index] * (0.5 * res)
    rows, cols = geometry.cell_from_world(points[:, 0], points[:, 1])
    return rows, cols, index


def _known_wall_pixels(
    grid: AngleGrid, states: np.ndarray, captures: np.ndarray, width_px, faces: str = "seen"
):
    """(segments, each one's best pixels) of the known walls seen from the captures. faces
    "seen": the faces whose side a robot has seen (known_wall_segments); "all": every face
    between a known wall and the reachable known free space."""
    occupied = states == OCCUPIED  # what blocks a line of sight: every known wall
    reachable = reachable_known_free(states, grid.geometry, captures)
    if faces == "seen":
        segments = known_wall_segments(grid, reachable)
    else:
        segments = wall_segments(occupied, grid.geometry, reachable)
    return segments, segment_pixels(occupied, grid.geometry, segments, captures, width_px)


def poorly_imaged_shares(
    grid: AngleGrid,
    captures_xy,
    min_lengths_m=(0.0, FULL_SEGMENT_M),
    threshold_px: float = DEFAULT_THRESHOLD_PX,
) -> tuple[float | None, ...]:
    """The share of known wall segments under the threshold, by count (compute_quality's
    summary weighs them by length), counting for each of min_lengths_m only the segments at
    least that long (not a
    run's end or a slanted wall's step), from one scoring of the known walls: what the
    mission core's planner asks (MissionCore.poorly_imaged and full_poorly_imaged)."""
    captures = np.asarray(captures_xy, dtype=float).reshape(-1, 2)
    segments, pixels = _known_wall_pixels(grid, grid.collapsed(), captures, PAPER_WIDTH_PX)
    shares = (quality_summary(pixels[segments.length_m >= m], threshold_px) for m in min_lengths_m)
    return tuple(share["share_seen_under_threshold"] for share in shares)


@dataclass(frozen=True)
class PoorWalls:
    """The known wall segments no capture has yet imaged at threshold_px, and what blocks
    a line of sight to them: what a refining view could still lift (MissionCore.wall_gains)."""

    occupied: np.ndarray  # bool (rows, cols)
    geometry: GridGeometry
    segments: WallSegments
    captures: int
    """Captures these segments were scored from."""
    threshold_px: float = DEFAULT_THRESHOLD_PX

    @classmethod
    def of(
        cls,
        grid: AngleGrid,
        captures_xy,
        threshold_px: float = DEFAULT_THRESHOLD_PX,
        faces: str = "seen",
    ) -> PoorWalls:
        """The known walls of a 4-layer grid that the captures ((n, 2) metres) leave poor;
        faces as in _known_wall_pixels."""
        captures = np.asarray(captures_xy, dtype=float).reshape(-1, 2)
        states = grid.collapsed()
        segments, pixels = _known_wall_pixels(grid, states, captures, PAPER_WIDTH_PX, faces)
        poor = _subset(segments, pixels < threshold_px)
        return cls(states == OCCUPIED, grid.geometry, poor, len(captures), threshold_px)

    def lifted(self, captures_xy) -> PoorWalls:
        """These walls less the segments the later captures image at the threshold."""
        new = np.asarray(captures_xy, dtype=float).reshape(-1, 2)[self.captures :]
        if not len(new) or not len(self.segments):
            return self
        px = segment_pixels(self.occupied, self.geometry, self.segments, new, PAPER_WIDTH_PX)
        keep = _subset(self.segments, px < self.threshold_px)
        return replace(self, segments=keep, captures=self.captures + len(new))

    def gains(self, candidates_xy) -> np.ndarray:
        """int (k,): how many of these segments each candidate would image at the threshold."""
        return segments_reaching(
            self.occupied, self.geometry, self.segments, candidates_xy, self.threshold_px
        )


def _subset(segments: WallSegments, keep: np.ndarray) -> WallSegments:
    return WallSegments(segments.p0[keep], segments.p1[keep], segments.normal[keep])


def compute_quality(
    mission_id: int,
    grid: AngleGrid,
    captures_xy,
    width_px: int = PAPER_WIDTH_PX,
    threshold_px: float = DEFAULT_THRESHOLD_PX,
) -> QualityMap:
    """The quality map of a 4-layer team grid seen from `captures_xy` ((n, 2) metres)."""
    captures = np.asarray(captures_xy, dtype=float).reshape(-1, 2)
    geometry = grid.geometry
    states = grid.collapsed()
    segments, pixels = _known_wall_pixels(grid, states, captures, width_px)
    cell_px = np.full(states.shape, np.nan)
    if len(segments):
        rows, cols, index = segment_cells(segments, geometry)
        cell_px[rows, cols] = 0.0
        np.fmax.at(cell_px, (rows, cols), pixels[index])
    summary = quality_summary(pixels, threshold_px)
    summary.update(_length_shares(segments, pixels, threshold_px))
    return QualityMap(
        mission_id, len(captures), geometry, states, cell_px, pixels, summary, threshold_px
    )


def _length_shares(segments: WallSegments, pixels: np.ndarray, threshold_px: float) -> dict:
    """The summary's two shares as shares of the known wall's length, not of its pieces.
    Known walls break into pieces shorter than 10 cm wherever a run of seen faces ends (an
    unseen cell, a slanted wall's step), and such a piece rarely spans 20 px, so a count
    leans poor: office with 5 robots read 9.5 % by count, 6.0 % by length, 4.9 % in the
    ground truth's 10 cm segments (docs/viewer.md). The planner's bars read the count
    (poorly_imaged_shares), as they were chosen on it."""
    length = segments.length_m
    seen, low = pixels > 0, (pixels > 0) & (pixels < threshold_px)
    total, seen_m, low_m = float(length.sum()), float(length[seen].sum()), float(length[low].sum())
    return {
        "share_seen_under_threshold": round(low_m / seen_m, 4) if seen_m else None,
        "share_all_unseen_or_under": round((total - seen_m + low_m) / total, 4) if total else None,
    }


def quality_cells_rgb(q: QualityMap) -> np.ndarray:
    """uint8 (rows, cols, 3): the explored map in grey, known walls grey / red / green."""
    rgb = np.repeat(images.explored_grey(q.states)[..., None], 3, axis=2)
    wall = ~np.isnan(q.cell_px)
    px = np.where(wall, q.cell_px, 0.0)
    rgb[wall & (px == 0)] = UNSEEN_RGB
    rgb[wall & (px > 0) & (px < q.threshold_px)] = LOW_RGB
    rgb[wall & (px >= q.threshold_px)] = GOOD_RGB
    return rgb


def _worst_first(blocks: np.ndarray, axis: int) -> np.ndarray:
    """A block reducer for downscaled maps: red, then grey, then green, then the ground."""
    return np.max(blocks, axis=axis)


def quality_pixels(q: QualityMap) -> np.ndarray:
    """uint8 (H, W, 3) in the console's pixel frame (images.py); a downscaled block shows
    its lowest-quality wall, so one poor cell is never hidden by good neighbours."""
    rank = np.zeros(q.states.shape, dtype=np.uint8)  # 0 ground, 1 good, 2 unseen, 3 low
    wall = ~np.isnan(q.cell_px)
    px = np.where(wall, q.cell_px, 0.0)
    rank[wall & (px >= q.threshold_px)] = 1
    rank[wall & (px == 0)] = 2
    rank[wall & (px > 0) & (px < q.threshold_px)] = 3
    k = images.downscale_factor(q.geometry)
    if k == 1:
        return np.ascontiguousarray(quality_cells_rgb(q)[::-1])
    ground = images.image_from_cells(
        np.repeat(images.explored_grey(q.states)[..., None], 3, axis=2), k, 150,
        images.first_of_block,
    )  # fmt: skip
    worst = images.image_from_cells(rank, k, 0, _worst_first)
    colours = np.array([(0, 0, 0), GOOD_RGB, UNSEEN_RGB, LOW_RGB], dtype=np.uint8)
    return np.where(worst[..., None] > 0, colours[worst], ground).astype(np.uint8)


class QualityMaps:
    """Quality maps of recently viewed missions, one per mission, kept until the next
    panorama (an LRU of `max_entries`)."""

    def __init__(self, service, max_entries: int = 8):
        self.service = service
        self.max_entries = max_entries
        self._maps: OrderedDict[int, QualityMap] = OrderedDict()
        self._lock = threading.Lock()
        self._compute_lock = threading.Lock()

    def get(self, mission_id: int) -> QualityMap | None:
        """The mission's map now; None before its first panorama. Blocking; LookupError for
        an unknown mission."""
        grid, panoramas = self.service.mission_grid(mission_id, 4)
        if not panoramas:
            return None
        with self._lock:
            cached = self._maps.get(mission_id)
        if cached is not None and cached.panoramas == len(panoramas):
            return cached
        with self._compute_lock:  # one kernel at a time: it uses every core
            captures = [(p.x, p.y) for p in panoramas]
            q = compute_quality(mission_id, grid, captures)
        with self._lock:
            self._maps[mission_id] = q
            self._maps.move_to_end(mission_id)
            while len(self._maps) > self.max_entries:
                self._maps.popitem(last=False)
        return q


def compare_with_ground_truth(world_name: str, robots: int = 1, seed: int = 0) -> dict:
    """The live figure at a simulated mission's end (the team grid the robots built, as a
    live mission's) next to `vantage evaluate`'s ground-truth figure for its captures."""
    from server.evaluation.report import evaluate_captures
    from server.missions.simulation import SimOptions, SimulatedMission
    from server.worlds.world import load_world

    world = load_world(world_name)
    options = SimOptions(planner="angle", robots=robots, seed=seed, panorama_width=None)
    result = SimulatedMission(world, options).run(lambda capture: None)
    xy = [(c.x, c.y) for c in result.captures]
    t0 = time.perf_counter()
    live = compute_quality(0, result.team_grid, xy).summary
    live_s = time.perf_counter() - t0
    captures_doc = {"world": world.name, "captures": [{"x": x, "y": y} for x, y in xy]}
    truth = evaluate_captures(world, captures_doc)
    out = {"world": world_name, "robots": robots, "panoramas": len(xy)}
    for key in ("share_seen_under_threshold", "share_all_unseen_or_under", "segments"):
        out[f"live_{key}"], out[f"truth_{key}"] = live[key], truth[key]
    a, b = live["share_seen_under_threshold"], truth["share_seen_under_threshold"]
    out["difference_points"] = None if a is None or b is None else round(100 * (a - b), 2)
    out["live_map_seconds"] = round(live_s, 3)
    return out


def main(argv=None) -> None:
    """python -m server.missions.quality_map WORLD [--robots N]: the comparison as JSON."""
    import argparse
    import json

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("world")
    parser.add_argument("--robots", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(json.dumps(compare_with_ground_truth(args.world, args.robots, args.seed)))


if __name__ == "__main__":
    main()
