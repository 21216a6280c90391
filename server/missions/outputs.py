"""Files a headless mission writes (SPEC 2.4): captures, metrics, explored map, panoramas."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from server import __version__
from server.evaluation.visibility import covered_cells, reachable_from_any
from server.explore.geometry import FREE
from server.missions.simulation import MissionResult
from server.robots.stitch import encode_color_png, encode_depth_png
from server.worlds.rosmap import write_map

COVERAGE_REACH_M = 4.5


def captures_document(result: MissionResult) -> dict:
    return {
        "world": result.world.name,
        "planner": result.options.planner,
        "seed": result.options.seed,
        "start": [list(s) for s in result.starts],
        "captures": [c.to_dict() for c in result.captures],
        "termination": result.termination,
    }


def run_metrics(result: MissionResult) -> dict:
    """Run statistics: area, coverage, paths, bytes shared, times."""
    world = result.world
    res2 = world.geometry.resolution_m**2
    reachable = reachable_from_any(world.solid, world.geometry, result.starts)
    seen = covered_cells(
        world.solid,
        world.geometry,
        [(c.x, c.y) for c in result.captures],
        COVERAGE_REACH_M,
        reachable,
    )
    known_free = result.team_grid.collapsed() == FREE
    robot_hours = sum(r.t for r in result.robots) / 3600.0
    panoramas = len(result.captures)
    return {
        "version": __version__,
        "panoramas": panoramas,
        "area_covered_m2": round(float(np.count_nonzero(known_free)) * res2, 2),
        "reachable_free_m2": round(float(np.count_nonzero(reachable)) * res2, 2),
        "coverage_line_of_sight": round(float(seen.sum() / max(1, reachable.sum())), 4),
        "path_length_m": [round(r.travelled_m, 2) for r in result.robots],
        "bytes_shared": result.bytes_shared,
        "messages_shared": result.messages,
        "bytes_per_panorama": round(result.bytes_shared / max(1, panoramas), 1),
        "bytes_per_robot_hour": round(result.bytes_shared / robot_hours, 1) if robot_hours else 0,
        "sim_seconds": round(result.sim_seconds, 1),
        "wall_seconds": round(result.wall_seconds, 2),
        "decisions": len(result.decisions),
        "termination": result.termination,
    }


def quality_metrics(result: MissionResult) -> dict:
    """SPEC 1.6 on the run's captures against its world's ground truth: the shares of 10 cm
    wall segments under 20 px and the histogram of pixels per 10 cm segment, scored and named as
    `vantage evaluate`'s report.json (its area and panoramas are run_metrics' own). Empty
    for a run without captures."""
    from server.evaluation.metric import PAPER_WIDTH_PX, SEGMENT_M, quality_summary
    from server.evaluation.report import score_captures

    if not result.captures:
        return {}
    _, pixels, _, _ = score_captures(result.world, captures_document(result))
    return {"width_px": PAPER_WIDTH_PX, "segment_m": SEGMENT_M, **quality_summary(pixels)}


def panorama_metadata(result: MissionResult, k: int) -> dict:
    capture = result.captures[k]
    meta = {"robot": capture.robot, "index": capture.index, "t": capture.t}
    panorama = result.panoramas[k]
    if panorama is not None:
        meta.update(panorama.metadata())
    return meta


def write_outputs(
    result: MissionResult, out_dir: Path, extra_metrics: dict | None = None, quality: bool = True
) -> dict:
    """The SPEC 2.4 files. metrics.json holds the run statistics and, with `quality`, the
    SPEC 1.6 report (quality_metrics); the benchmark passes False and writes the full
    report beside it as report.json."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "captures.json").write_text(json.dumps(captures_document(result), indent=1))
    metrics = run_metrics(result)
    if quality:
        metrics.update(quality_metrics(result))
    metrics.update(extra_metrics or {})
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    write_map(out_dir / "map.yaml", result.team_grid.collapsed(), result.world.geometry)
    for k, panorama in enumerate(result.panoramas):
        if panorama is None:
            continue
        capture = result.captures[k]
        folder = out_dir / "panoramas" / str(capture.robot)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{capture.index}_color.png").write_bytes(encode_color_png(panorama))
        (folder / f"{capture.index}_depth.png").write_bytes(encode_depth_png(panorama))
        (folder / f"{capture.index}.json").write_text(json.dumps(panorama_metadata(result, k)))
    return metrics
