"""`vantage explore` (SPEC 2.4) and `vantage evaluate` (SPEC 1.6): one simulated mission, and
the image-quality metric on its captures."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from server.cli.common import (
    CliError,
    log,
    panorama_width,
    parse_point,
    resolve_world,
    whole_number,
)
from server.explore.registry import DEFAULT_PLANNER, PLANNER_NAMES
from server.missions.core import ASSIGNMENTS, GREEDY


def _explore(args: argparse.Namespace) -> None:
    from server.missions.explore import run_explore

    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out} is a file, not a folder")
    if args.match_panoramas is not None and args.planner != "augmented-frontier":
        raise CliError(f"--match-panoramas is for augmented-frontier, not {args.planner}")
    world = resolve_world(args.world)
    try:
        summary = run_explore(world, args, log)
    except ValueError as exc:  # WorldError, MapError and bad options are all ValueErrors
        raise CliError(str(exc)) from exc
    except OSError as exc:
        raise CliError(f"cannot write the outputs to {args.out}: {exc}") from exc
    print(summary)


def _evaluate(args: argparse.Namespace) -> None:
    from server.evaluation.report import write_evaluation

    try:
        doc = json.loads(args.captures.read_text())
    except OSError as exc:
        raise CliError(f"cannot read {args.captures}: {exc.strerror or exc}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CliError(f"{args.captures} is not valid JSON: {exc}") from exc
    world = resolve_world(args.world)
    if isinstance(doc, dict) and doc.get("world") not in (None, world.name):
        log(f"vantage: note: the captures were made on '{doc['world']}', scored on '{world.name}'")
    out = args.out if args.out is not None else args.captures.parent
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} is a file, not a folder")
    if (
        args.width <= 0
        or not (math.isfinite(args.threshold) and args.threshold >= 0)
        or (
            args.max_range is not None
            and not (math.isfinite(args.max_range) and args.max_range > 0)
        )
    ):
        raise CliError(
            "--width and --max-range must be positive, --threshold >= 0, both finite numbers"
        )
    try:
        report = write_evaluation(world, doc, out, args.width, args.threshold, args.max_range)
    except ValueError as exc:
        raise CliError(f"{args.captures}: {exc}") from exc
    except OSError as exc:
        raise CliError(f"cannot write the report to {out}: {exc}") from exc
    _note_blind_captures(world, doc)
    share = report["share_seen_under_threshold"]
    share_text = "n/a" if share is None else f"{100 * share:.1f} %"
    print(
        f"{report['world']}: {report['panoramas']} panoramas, {report['area_covered_m2']} m2"
        f" in line of sight, {report['segments_seen']}/{report['segments']} segments seen,"
        f" {share_text} of seen under {args.threshold:g} px; wrote {out}"
    )
    if args.json:
        print(json.dumps(report))


def _note_blind_captures(world, doc: dict) -> None:
    """A note for captures that can see nothing: none at all, or one inside a wall."""
    import numpy as np

    from server.evaluation.report import capture_points

    xy = capture_points(doc)
    if len(xy) == 0:
        log("vantage: note: the captures list is empty, so every wall segment is unseen")
        return
    rows, cols = world.geometry.cell_from_world(xy[:, 0], xy[:, 1])
    walled = np.flatnonzero(world.solid[rows, cols])
    if len(walled):
        k = walled[0]
        log(
            f"vantage: note: {len(walled)} capture(s) lie inside a wall or obstacle of "
            f"'{world.name}' and see nothing (the first: capture {k} at "
            f"({xy[k, 0]:g}, {xy[k, 1]:g}))"
        )


def add_explore(commands) -> None:
    explore = commands.add_parser("explore", help="run a headless simulated mission")
    explore.add_argument(
        "--world",
        required=True,
        help="built-in world (hallway, office, lab, small_house, willow, ...) or YAML",
    )
    explore.add_argument(
        "--planner",
        default=DEFAULT_PLANNER,
        choices=PLANNER_NAMES,
    )
    explore.add_argument("--robots", type=int, default=1)
    explore.add_argument(
        "--start",
        type=parse_point,
        action="append",
        help="X,Y in metres, once per robot (default: the world's starts, then beside the first)",
    )
    explore.add_argument("--seed", type=whole_number(0), default=0)
    explore.add_argument(
        "--assignment",
        default=GREEDY,
        choices=ASSIGNMENTS,
        help="how robots needing goals at once share them (default greedy; docs/benchmarks.md)",
    )
    explore.add_argument(
        "--match-panoramas",
        type=int,
        help="augmented-frontier: panorama count (default: the angle run's)",
    )
    explore.add_argument("--max-panoramas", type=int, help="stop after this many panoramas")
    images = explore.add_mutually_exclusive_group()
    images.add_argument(
        "--panorama-width",
        type=panorama_width,
        default=2048,
        help="stitched width in pixels (8229 is paper grade)",
    )
    images.add_argument("--no-images", action="store_true", help="skip rendering and stitching")
    explore.add_argument("--out", required=True, type=Path, help="output folder")
    explore.add_argument("--quiet", action="store_true", help="no progress bar")
    explore.set_defaults(run=_explore)


def add_evaluate(commands) -> None:
    evaluate = commands.add_parser(
        "evaluate", help="score a captures.json with the image-quality metric (SPEC 1.6)"
    )
    evaluate.add_argument("--world", required=True, help="built-in name or YAML")
    evaluate.add_argument("--captures", required=True, type=Path, help="a captures.json (2.4)")
    evaluate.add_argument("--out", type=Path, help="folder (default: the captures file's)")
    evaluate.add_argument("--width", type=int, default=8229, help="panorama pixels per 360 deg")
    evaluate.add_argument(
        "--threshold", type=float, default=20.0, help="pixels a wall segment must span"
    )
    evaluate.add_argument("--max-range", type=float, help="metres; default: no limit")
    evaluate.add_argument("--json", action="store_true", help="also print the report as JSON")
    evaluate.set_defaults(run=_evaluate)
