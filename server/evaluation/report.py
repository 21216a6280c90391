"""Score a capture list (SPEC 2.4 captures.json) on a world's ground truth: the 1.6 report."""

from __future__ import annotations

import math

import numpy as np

from server.evaluation.metric import (
    DEFAULT_THRESHOLD_PX,
    PAPER_WIDTH_PX,
    WallSegments,
    quality_summary,
    segment_pixels,
    wall_segments,
)
from server.evaluation.visibility import covered_cells, reachable_free

COVERAGE_REACH_M = 4.5
"""Line-of-sight reach for the area covered; the same as `vantage explore`'s metrics.json."""

# SPEC 1.6: the paper's figures, for comparison on the worlds it used.
PAPER_FIGURES = {
    "hallway": {
        "angle": {"area_covered_m2": 110.9, "panoramas": 11, "share_seen_under_threshold": 0.114},
        "frontier": {
            "area_covered_m2": 105.9,
            "panoramas": 6,
            "share_seen_under_threshold": 0.335,
        },
        "augmented-frontier": {"panoramas": 11, "share_seen_under_threshold": 0.179},
    },
    "office": {
        "robots": 5,
        "angle": {"area_covered_m2": 572.0, "panoramas": 140},
        "frontier": {"area_covered_m2": 571.3, "panoramas": 38},
    },
}


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def capture_points(captures_doc) -> np.ndarray:
    """float (n, 2): the capture positions of a captures document; ValueError if malformed."""
    if not isinstance(captures_doc, dict):
        raise ValueError("a captures document is a JSON object with a 'captures' list")
    captures = captures_doc.get("captures")
    if not isinstance(captures, list):
        raise ValueError("the captures document has no 'captures' list")
    xy = np.zeros((len(captures), 2))
    for k, capture in enumerate(captures):
        if not isinstance(capture, dict):
            raise ValueError(f"capture {k} is not an object with 'x' and 'y'")
        for j, key in enumerate("xy"):
            if key not in capture:
                raise ValueError(f"capture {k} has no '{key}'")
            xy[k, j] = _number(capture[key], f"capture {k} '{key}'")
    return xy


def _starts(world, captures_doc) -> list[tuple[float, float]]:
    starts = captures_doc.get("start")
    if not starts:
        return list(world.starts)
    try:
        return [(float(s[0]), float(s[1])) for s in starts]
    except (TypeError, ValueError, IndexError):
        raise ValueError("'start' must be a list of [x, y] points") from None


def _check_inside(world, xy: np.ndarray) -> None:
    g = world.geometry
    rows, cols = g.cell_from_world(xy[:, 0], xy[:, 1])
    for k in np.flatnonzero(~g.contains(rows, cols)):
        raise ValueError(f"capture {k} at ({xy[k, 0]}, {xy[k, 1]}) is outside the map")


def score_captures(
    world,
    captures_doc,
    width_px: int = PAPER_WIDTH_PX,
    max_range_m: float | None = None,
) -> tuple[WallSegments, np.ndarray, np.ndarray, np.ndarray]:
    """(segments, pixels (n,), capture xy (k, 2), reachable (rows, cols)); ValueError if bad."""
    xy = capture_points(captures_doc)
    _check_inside(world, xy)
    reachable = np.zeros(world.geometry.shape, dtype=bool)
    for start in _starts(world, captures_doc):
        reachable |= reachable_free(world.solid, world.geometry, start)
    segments = wall_segments(world.solid, world.geometry, reachable)
    pixels = segment_pixels(world.solid, world.geometry, segments, xy, width_px, max_range_m)
    return segments, pixels, xy, reachable


def build_report(
    world,
    captures_doc,
    pixels: np.ndarray,
    xy: np.ndarray,
    reachable: np.ndarray,
    width_px: int,
    threshold_px: float,
    max_range_m: float | None,
) -> dict:
    """The JSON report from an already computed score."""
    res2 = world.geometry.resolution_m**2
    seen = covered_cells(world.solid, world.geometry, xy, COVERAGE_REACH_M, reachable)
    summary = quality_summary(pixels, threshold_px)
    panoramas = len(xy)
    share = summary["share_seen_under_threshold"]
    well_imaged = int(np.count_nonzero(pixels >= threshold_px))
    report = {
        "world": world.name,
        "captures_world": captures_doc.get("world"),
        "planner": captures_doc.get("planner"),
        "seed": captures_doc.get("seed"),
        "width_px": width_px,
        "max_range_m": max_range_m,
        "panoramas": panoramas,
        "area_covered_m2": round(float(seen.sum()) * res2, 2),
        "area_covered_note": (
            f"m2 of reachable free cells whose centre a capture sees within {COVERAGE_REACH_M} m"
        ),
        "reachable_free_m2": round(float(reachable.sum()) * res2, 2),
        "segment_m": 0.1,
        **summary,
        "efficiency": {
            "panoramas": panoramas,
            "share_seen_under_threshold": share,
            "well_imaged_segments_per_panorama": (
                round(well_imaged / panoramas, 2) if panoramas else None
            ),
        },
    }
    if world.name in PAPER_FIGURES:
        report["paper"] = PAPER_FIGURES[world.name]
    return report


def evaluate_captures(
    world,
    captures_doc,
    width_px: int = PAPER_WIDTH_PX,
    threshold_px: float = DEFAULT_THRESHOLD_PX,
    max_range_m: float | None = None,
) -> dict:
    """The SPEC 1.6 report of a captures document on world; ValueError on a malformed doc."""
    return _scored_report(world, captures_doc, width_px, threshold_px, max_range_m)[0]


def _scored_report(world, captures_doc, width_px, threshold_px, max_range_m):
    """The report and the score it was built from: (report, segments, pixels, xy, reachable)."""
    segments, pixels, xy, reachable = score_captures(world, captures_doc, width_px, max_range_m)
    report = build_report(
        world, captures_doc, pixels, xy, reachable, width_px, threshold_px, max_range_m
    )
    return report, segments, pixels, xy, reachable


def capture_sequences(captures_doc) -> list[np.ndarray]:
    """Per robot, its capture points in order: the paths drawn when the doc has no 'paths'."""
    paths = captures_doc.get("paths")
    if isinstance(paths, list):
        return [np.asarray(p, dtype=float).reshape(-1, 2) for p in paths]
    by_robot: dict = {}
    for capture in captures_doc.get("captures", []):
        by_robot.setdefault(capture.get("robot", 0), []).append((capture["x"], capture["y"]))
    return [np.asarray(v, dtype=float) for _, v in sorted(by_robot.items(), key=str)]


def write_evaluation(
    world,
    captures_doc,
    out_dir,
    width_px: int = PAPER_WIDTH_PX,
    threshold_px: float = DEFAULT_THRESHOLD_PX,
    max_range_m: float | None = None,
) -> dict:
    """Write out_dir/report.json, histogram.png and map.png; returns the report."""
    import json
    from pathlib import Path

    from server.evaluation.figures import histogram_png, map_png

    report, segments, pixels, xy, reachable = _scored_report(
        world, captures_doc, width_px, threshold_px, max_range_m
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    title = f"{world.name} / {report['planner'] or '?'} / {len(xy)} panoramas"
    (out / "histogram.png").write_bytes(
        histogram_png(report["histogram_counts"], report["histogram_edges_px"], threshold_px, title)
    )
    paths = capture_sequences(captures_doc)
    (out / "map.png").write_bytes(
        map_png(world, reachable, segments, pixels, xy, paths, title=title)
    )
    return report
