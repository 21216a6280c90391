"""04: how much could a better refining order buy? The angle planner with a ground-truth oracle.

The default planner ranks refining views by the known wall segments under 20 px each would
image at 20 px or more, read off the team's own map (server/missions/quality_map.py). That
map is an estimate: its walls are the faces the robots have seen, cut into 10 cm pieces.
This script swaps the estimate for the truth. The planner's `wall_gains` counts, for each
candidate, the ground-truth wall segments (the metric's, SPEC 1.6) that no panorama has yet
imaged at 20 px and that a panorama there would. Nothing else changes: CSQMI still decides
which views are worth a panorama, and when the mission stops.

No robot can plan like this; the oracle only bounds what a better estimate could give.

It reads a finished `vantage benchmark` folder (--bench) for its frontier, occupancy and
augmented frontier runs and its angle runs. It runs the oracle once per world and seed and
prints, per world, issue 11's time target and the mean shares over the curves, for the
benchmark's angle runs and for the oracle's, one JSON line each:

    vantage benchmark --seeds 3 --out out/full
    python examples/04_refine_oracle.py --bench out/full \\
        --worlds hallway out/full/worlds/curved-1.yaml [--set refine_pool=100000]

`--set` gives the oracle's angle planner options (server/explore/decision.py), as `vantage
benchmark --set` does. One-robot worlds only. Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from server.evaluation.curves import quality_curves
from server.evaluation.metric import (
    DEFAULT_THRESHOLD_PX,
    WallSegments,
    segment_pixels,
    segments_reaching,
)
from server.evaluation.report import curve_fields, score_captures
from server.evaluation.runs import seeded_starts, world_of
from server.explore.decision import PlannerOptions
from server.missions.outputs import captures_document
from server.missions.parameters import parse_option
from server.missions.simulation import SimOptions, SimulatedMission

TIME_TARGET = "angle reaches frontier's final share within frontier's mission time"


class TruthGains:
    """wall_gains from the ground truth: for candidate poses (k, 2), how many of the world's
    wall segments still under 20 px (unseen included) a panorama at each would image at 20 px
    or more, given the captures so far (`captures()`, (n, 2) metres)."""

    def __init__(self, world, starts, captures: Callable[[], np.ndarray]):
        self.world = world
        # The metric's segments: score_captures's rule for the reachable walls, no captures.
        self.segments, *_ = score_captures(world, {"start": starts, "captures": []})
        self.captures = captures
        self._best = np.zeros(len(self.segments))
        self._scored = 0

    def poor(self) -> WallSegments:
        """The segments no capture so far images at the threshold."""
        xy = np.asarray(self.captures(), dtype=float).reshape(-1, 2)
        if len(xy) > self._scored:
            new = segment_pixels(self.world.solid, self.world.geometry, self.segments,
                                 xy[self._scored:])  # fmt: skip
            self._best = np.maximum(self._best, new)
            self._scored = len(xy)
        keep = self._best < DEFAULT_THRESHOLD_PX
        s = self.segments
        return WallSegments(s.p0[keep], s.p1[keep], s.normal[keep])

    def __call__(self, candidates_xy) -> np.ndarray:
        return segments_reaching(self.world.solid, self.world.geometry, self.poor(), candidates_xy)


def oracle_run(world_text: str, seed: int, options: dict) -> dict:
    """The angle planner's run of one world and seed with TruthGains as its wall gains: the
    summary fields the curves read (seed, termination and the curve_* fields)."""
    world = world_of(world_text)
    starts = seeded_starts(world, 1, seed)
    sim = SimOptions(planner="angle", robots=1, starts=starts, seed=seed, panorama_width=None)
    if options:
        sim = replace(sim, planner_options=replace(sim.planner_options, **options))
    mission = SimulatedMission(world, sim)
    core = mission.core
    core.wall_gains = TruthGains(world, starts, lambda: [(c.x, c.y) for c in core.captures])
    result = mission.run()
    doc = captures_document(result)
    return {"seed": seed, "termination": result.termination,
            **curve_fields(world, doc, result.sim_seconds)}  # fmt: skip


def benchmark_runs(folder: Path) -> list[dict]:
    runs = [json.loads(p.read_text()) for p in sorted(folder.glob("runs/*/*/*/summary.json"))]
    return [r for r in runs if "error" not in r]


def world_line(world: dict, label: str) -> dict:
    """The time target and the means over the curves of one world's angle runs."""
    target = next(t for t in world["curve_targets"] if t["target"] == TIME_TARGET)
    angle = world["planners"]["angle"]
    gap = world["gap_target"]
    return {
        "world": world["world"],
        "angle": label,
        "reaches_s": None if target["value"] is None else round(target["value"], 1),
        "frontier_s": round(target["bound"], 1),
        "time_target_met": target["met"],
        "worst_gap_pp": gap["pp"] if gap else None,
        "panoramas": angle["finish_panoramas"]["mean"],
        "mean_all_by_panoramas": round(100 * angle["mean_all_to_horizon"]["mean"], 2),
        "mean_all_by_time": round(100 * angle["time_mean_all_to_horizon"]["mean"], 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", type=Path, required=True, help="a vantage benchmark --out")
    parser.add_argument("--worlds", nargs="+", required=True, help="one-robot worlds")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--set", nargs="+", default=[], metavar="NAME=VALUE")
    args = parser.parse_args()
    try:
        options = dict(parse_option(item) for item in args.set)
        PlannerOptions(**options)
    except ValueError as exc:
        parser.error(f"--set: {exc}")
    base = [r for r in benchmark_runs(args.bench) if r["seed"] < args.seeds]
    for text in args.worlds:
        name = world_of(text).name
        mine = [r for r in base if r["world"] == name and r["robots"] == 1]
        if not {r["planner"] for r in mine} >= {"angle", "frontier"}:
            parser.error(f"{args.bench} has no one-robot angle and frontier runs of {name}")
        oracle = [
            {**r, **oracle_run(text, r["seed"], options)}
            for r in mine
            if r["planner"] == "angle" and r["seed"] < args.seeds
        ]
        others = [r for r in mine if r["planner"] != "angle"]
        for label, angle in (("benchmark", [r for r in mine if r["planner"] == "angle"]),
                             ("oracle", oracle)):  # fmt: skip
            (world,) = quality_curves(others + angle)
            print(json.dumps(world_line(world, label)), flush=True)


if __name__ == "__main__":
    main()
