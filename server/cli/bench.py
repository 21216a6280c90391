"""`vantage bench`: the engine, camera and server-load benchmarks (docs/benchmarks.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from server.cli.common import (
    CliError,
    emit,
    log,
    parse_point,
    positive_metres,
    resolve_map,
    resolve_world,
    whole_number,
)

DEFAULT_BENCH_MAP = "small_house"


def _load(args: argparse.Namespace) -> None:
    from server.bench.load import LoadOptions, run_load
    from server.bench.postgres import PostgresUnavailableError

    if args.missions < 1 or args.robots < 1:
        raise CliError("--missions and --robots take positive whole numbers")
    options = LoadOptions(
        missions=args.missions, robots=args.robots, world=args.world or LoadOptions.world,
        database=args.database, max_panoramas=args.max_panoramas,
    )  # fmt: skip
    try:
        emit(run_load(options, log), args.json)
    except PostgresUnavailableError as exc:
        raise CliError(f"{exc} (or give --database sqlite or a URL)") from None


def _bench(args: argparse.Namespace) -> None:
    from server.bench import engine
    from server.explore.planners import PlannerOptions

    if args.what == "export":
        from server.bench.export import bench_run_folder, bench_stored

        if args.stored or not args.run_dir:
            result = bench_stored(log, args.run_dir)
        else:
            result = bench_run_folder(args.run_dir, log)
        emit(result, args.json)
        return
    if args.what == "team":
        _team(args)
        return
    if args.what == "stitch":
        from server.bench.stitch import measure

        emit(measure(args.world or "hallway", repeats=args.repeats), args.json)
        return
    if args.what == "load":
        _load(args)
        return
    world = resolve_map(args.map)
    start = args.start
    if not world.geometry.contains(*world.geometry.cell_of_point(*start)):
        raise CliError(f"--start {start[0]:g},{start[1]:g} is outside the map {args.map}")
    options = PlannerOptions(candidate_stride=args.candidate_stride)
    if args.what == "reward":
        try:
            result = engine.bench_reward(
                world, start, args.known_radius, args.stride, args.beams, args.reference, log
            )
        except ValueError as exc:
            raise CliError(str(exc)) from None
        if "reference_seconds" in result:
            ref = result.pop("reference_seconds")
            log(
                json.dumps({"reference_seconds": ref, "speedup": round(ref / result["seconds"], 1)})
            )
    elif args.what == "kernel":
        result = engine.bench_kernel(world, start, args.known_radius, args.count, log)
    elif args.what == "incremental":
        result = engine.bench_incremental(world, start, args.panoramas, options, log)
    else:
        result = engine.bench_planner(world, start, args.panoramas, options, args.count, log)
    emit(result, args.json)


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected team sizes like 1,2,5, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"team sizes must be >= 1, got {text!r}")
    return sizes


def _assignments(text: str) -> tuple[str, ...]:
    from server.missions.core import ASSIGNMENTS

    names = tuple(text.split(","))
    unknown = [n for n in names if n not in ASSIGNMENTS]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown assignment {unknown[0]!r}: one of {', '.join(ASSIGNMENTS)}"
        )
    return names


def _team(args: argparse.Namespace) -> None:
    from server.bench.team import sweep, write_report
    from server.cli.common import CliError

    world = resolve_world(args.world or "willow")  # checks the name before the long runs
    out = args.out or Path("out") / f"team-{world.name}"
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} is a file, not a folder")
    rows = sweep(world.name, args.sizes, args.assignments, out, workers=args.workers, log=log)
    report = write_report(rows, out, world.name)
    log(f"wrote {report}")
    emit({"world": world.name, "runs": rows} if args.json else {"report": str(report)}, args.json)


def add_bench(commands) -> None:
    bench = commands.add_parser("bench", help="engine benchmarks (see docs/benchmarks.md)")
    bench.add_argument(
        "what",
        choices=["reward", "kernel", "incremental", "planner", "stitch", "export", "load", "team"],
    )
    bench.add_argument("--map", default=DEFAULT_BENCH_MAP, help="ROS map YAML or shipped map name")
    bench.add_argument("--start", type=parse_point, default=(0.33, -0.27), help="X,Y in metres")
    bench.add_argument(
        "--known-radius", type=positive_metres, default=6.0, help="metres (reward, kernel)"
    )
    bench.add_argument(
        "--stride", type=whole_number(1), default=1, help="pose stride in cells (reward)"
    )
    bench.add_argument(
        "--beams", type=whole_number(1), default=360, help="beams per panorama (reward)"
    )
    bench.add_argument(
        "--reference",
        action="store_true",
        help="also time the straightforward numba reward surface (reward)",
    )
    bench.add_argument(
        "--count", type=whole_number(1), default=2000, help="beams (kernel), repeats (planner)"
    )
    bench.add_argument(
        "--panoramas",
        type=whole_number(1),
        default=12,
        help="panoramas explored before measuring (incremental, planner)",
    )
    bench.add_argument(
        "--candidate-stride", type=whole_number(1), default=4, help="planner candidate stride"
    )
    bench.add_argument(
        "--world",
        help="world for the camera (stitch: hallway), the missions (load: office) "
        "or the team runs (team: willow)",
    )
    bench.add_argument("--missions", type=int, default=10, help="concurrent missions (load)")
    bench.add_argument("--robots", type=int, default=3, help="sim robots per mission (load)")
    bench.add_argument(
        "--max-panoramas", type=int, default=12, help="panorama budget per mission (load)"
    )
    bench.add_argument(
        "--database",
        default="postgresql",
        help="load: postgresql (a throwaway local server), sqlite, or a database URL",
    )
    bench.add_argument("--repeats", type=int, default=5, help="timed repeats (stitch)")
    bench.add_argument(
        "--run",
        dest="run_dir",
        type=Path,
        help="export: a `vantage explore` folder (default: a stored 100-panorama mission)",
    )
    bench.add_argument(
        "--stored", action="store_true", help="export: store --run's mission first, as a server"
    )
    team = bench.add_argument_group("team")
    team.add_argument("--sizes", type=_sizes, default=(1, 2, 5, 10, 20), help="team sizes")
    team.add_argument(
        "--assignments", type=_assignments, default=("greedy",), help="greedy,auction"
    )
    team.add_argument("--workers", type=int, default=1, help="runs in parallel processes")
    team.add_argument("--out", type=Path, help="report folder (default out/team-WORLD)")
    bench.add_argument("--json", action="store_true", help="print one JSON line last")
    bench.set_defaults(run=_bench)
