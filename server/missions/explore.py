"""`vantage explore`: one headless simulated mission, its files and a one-line summary."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from tqdm import tqdm

from server.missions.outputs import write_outputs
from server.missions.simulation import SimOptions, SimulatedMission, augment
from server.robots.sensing import SimulatedSensor
from server.worlds.world import World


def _options(args: argparse.Namespace, planner: str) -> SimOptions:
    starts = tuple(args.start) if args.start else None
    if starts is not None and len(starts) != args.robots:
        raise ValueError(f"--start was given {len(starts)} times for {args.robots} robots")
    return SimOptions(
        planner=planner,
        robots=args.robots,
        starts=starts,
        seed=args.seed,
        max_panoramas=args.max_panoramas,
        panorama_width=None if args.no_images else args.panorama_width,
        assignment=args.assignment,
    )


def _run(world: World, options: SimOptions, label: str, quiet: bool):
    mission = SimulatedMission(world, options)
    with tqdm(
        total=options.max_panoramas, desc=label, unit="pano", disable=quiet, leave=False
    ) as bar:
        result = mission.run(lambda capture: bar.update(1))
    return mission, result


def run_explore(world: World, args: argparse.Namespace, log: Callable[[str], None]) -> str:
    options = _options(args, args.planner)
    extra = {}
    if args.planner == "augmented-frontier":
        count = args.match_panoramas
        if count is not None and count < 1:
            raise ValueError(f"--match-panoramas must be >= 1, got {count}")
        if count is None:
            _, angle = _run(world, _options(args, "angle"), "angle run (for the count)", args.quiet)
            count = len(angle.captures)
            log(f"matching the angle-aware run: {count} panoramas")
        _, result = _run(world, options, "frontier run", args.quiet)
        frontier_count = len(result.captures)
        sensor = SimulatedSensor(world, options.camera, options.panorama_width, seed=options.seed)
        result = augment(result, count, sensor)
        extra = {"matched_panoramas": count, "frontier_panoramas": frontier_count}
    else:
        _, result = _run(world, options, f"{args.planner} on {world.name}", args.quiet)
    metrics = write_outputs(result, args.out, extra)
    return (
        f"{world.name}: {args.planner}, {args.robots} robot(s), {metrics['panoramas']} panoramas, "
        f"{metrics['area_covered_m2']} m2 known free, coverage "
        f"{100 * metrics['coverage_line_of_sight']:.1f}% of reachable, "
        f"{metrics['bytes_per_panorama']:.0f} B shared/panorama, {metrics['wall_seconds']:.1f} s "
        f"wall; stopped: {result.termination} -> {args.out}"
    )
