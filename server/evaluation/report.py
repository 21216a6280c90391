"""Score a capture list (SPEC 2.4 captures.json) on a world's ground truth: the 1.6 report."""

from __future__ import annotations

import math

import numpy as np

from server.evaluation.metric import (
    DEFAULT_THRESHOLD_PX,
    PAPER_WIDTH_PX,
    WallSegments,
    quality_curve,
    quality_summary,
    segment_pixels,
    wall_segments,
)
from server.evaluation.visibility import covered_cells, reachable_from_any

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


def finite_value(value, what: str) -> float:
    """value as a float; ValueError naming `what` unless it is a finite JSON number."""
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
            xy[k, j] = finite_value(capture[key], f"capture {k} '{key}'")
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
    """ValueError naming the first capture off the map (compared in metres, so 1e308 is
    refused without a cell index that overflows)."""
    g = world.geometry
    x0, y0 = g.origin_x_m, g.origin_y_m
    x1, y1 = x0 + g.cols * g.resolution_m, y0 + g.rows * g.resolution_m
    inside = (xy[:, 0] >= x0) & (xy[:, 0] < x1) & (xy[:, 1] >= y0) & (xy[:, 1] < y1)
    for k in np.flatnonzero(~inside):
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
    reachable = reachable_from_any(world.solid, world.geometry, _starts(world, captures_doc))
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


CURVE_DIGITS = 4
"""Decimals of the stored curves (as the report's shares)."""


def _time_mean(curve_all: list[float], t_s: list[float], end_s: float) -> float | None:
    """The time-weighted mean of the step function that is curve_all[k] from the k-th
    capture's time to the next one's (curve_all[0] from t = 0), over [0, end_s]."""
    edges = np.array([0.0, *t_s, max(end_s, t_s[-1] if t_s else 0.0)])
    widths = np.diff(edges)
    if widths.sum() <= 0:
        return None
    return float(np.dot(curve_all, widths) / widths.sum())


def curve_fields(world, captures_doc: dict, sim_seconds: float) -> dict:
    """The run's quality curves (the summary's curve_* fields): the blind-spot shares after
    the first k captures in time order, k = 0..n, the captures' times, the mission's end
    (its last robot's clock, or the last capture's time if later: augmented frontier's
    captures are placed after the frontier drive) and the means over the curve."""
    xy = capture_points(captures_doc)
    t_s = [float(c.get("t", 0.0)) for c in captures_doc["captures"]]
    order = sorted(range(len(t_s)), key=t_s.__getitem__)  # stable: ties keep file order
    # Only the wall segments: score_captures's rule for the reachable walls, no captures.
    segments, *_ = score_captures(world, {**captures_doc, "captures": []})
    curve = quality_curve(world.solid, world.geometry, segments, xy[order])
    rounded = {
        key: [None if math.isnan(v) else round(float(v), CURVE_DIGITS) for v in values]
        for key, values in curve.items()
    }
    t_sorted = [t_s[k] for k in order]
    end_s = max([float(sim_seconds), *t_sorted])
    mean_all = float(np.mean(rounded["all"][1:])) if t_sorted else None
    time_mean = _time_mean(rounded["all"], t_sorted, end_s)
    return {
        "curve_all": rounded["all"],
        "curve_seen": rounded["seen"],
        "curve_t": t_sorted,
        "curve_end_s": round(end_s, 3),
        "curve_mean_all": None if mean_all is None else round(mean_all, CURVE_DIGITS),
        "curve_time_mean_all": None if time_mean is None else round(time_mean, CURVE_DIGITS),
    }
