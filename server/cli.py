"""The `vantage` command: thin argument parsing that delegates to the modules."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from server.explore.registry import DEFAULT_PLANNER, PLANNER_NAMES
from server.worlds.shipped import MAPS_DIR, SHIPPED_MAPS

DEFAULT_BENCH_MAP = "small_house"


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    return x, y


def _resolve_map(text: str):
    from server.worlds.rosmap import MapError, load_map

    path = Path(text)
    if not path.suffix and not path.exists():
        path = MAPS_DIR / f"{text}.yaml"
    try:
        return load_map(path)
    except MapError as exc:
        raise CliError(str(exc)) from exc


def _log(message: str) -> None:
    print(message, file=sys.stderr)


def _emit(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")


def _bench(args: argparse.Namespace) -> None:
    from server.bench import engine
    from server.explore.planners import PlannerOptions

    if args.what == "stitch":
        from server.bench.stitch import measure

        _emit(measure(args.world, repeats=args.repeats), args.json)
        return
    world = _resolve_map(args.map)
    start = args.start
    options = PlannerOptions(candidate_stride=args.candidate_stride)
    if args.what == "reward":
        result = engine.bench_reward(
            world, start, args.known_radius, args.stride, args.beams, args.reference, _log
        )
        if "reference_seconds" in result:
            ref = result.pop("reference_seconds")
            _log(
                json.dumps({"reference_seconds": ref, "speedup": round(ref / result["seconds"], 1)})
            )
    elif args.what == "kernel":
        result = engine.bench_kernel(world, start, args.known_radius, args.count, _log)
    elif args.what == "incremental":
        result = engine.bench_incremental(world, start, args.panoramas, options, _log)
    else:
        result = engine.bench_planner(world, start, args.panoramas, options, args.count, _log)
    _emit(result, args.json)


def _world_source(text: str) -> str:
    """What load_world takes for a world argument: a built-in name (a drawn world or a
    shipped map), or a map YAML path given with or without its .yaml."""
    path = Path(text)
    if text not in SHIPPED_MAPS and path.suffix not in (".yaml", ".yml") and not path.exists():
        candidate = path.with_name(f"{path.name}.yaml")
        if candidate.exists():
            return str(candidate)
    return text


def _load_world(text: str):
    from server.worlds.errors import WorldError
    from server.worlds.world import load_world

    text = _world_source(text)
    try:
        return load_world(text)
    except WorldError as exc:
        raise CliError(str(exc)) from exc


def _explore(args: argparse.Namespace) -> None:
    from server.missions.explore import run_explore

    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out} is a file, not a folder")
    world = _load_world(args.world)
    try:
        summary = run_explore(world, args, _log)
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
    world = _load_world(args.world)
    if isinstance(doc, dict) and doc.get("world") not in (None, world.name):
        _log(f"vantage: note: the captures were made on '{doc['world']}', scored on '{world.name}'")
    out = args.out if args.out is not None else args.captures.parent
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} is a file, not a folder")
    if (
        args.width <= 0
        or args.threshold < 0
        or (args.max_range is not None and args.max_range <= 0)
    ):
        raise CliError("--width and --max-range must be positive, --threshold >= 0")
    try:
        report = write_evaluation(world, doc, out, args.width, args.threshold, args.max_range)
    except ValueError as exc:
        raise CliError(f"{args.captures}: {exc}") from exc
    except OSError as exc:
        raise CliError(f"cannot write the report to {out}: {exc}") from exc
    share = report["share_seen_under_threshold"]
    share_text = "n/a" if share is None else f"{100 * share:.1f} %"
    print(
        f"{report['world']}: {report['panoramas']} panoramas, {report['area_covered_m2']} m2"
        f" covered, {report['segments_seen']}/{report['segments']} segments seen,"
        f" {share_text} of seen under {args.threshold:g} px; wrote {out}"
    )
    if args.json:
        print(json.dumps(report))


DEFAULT_BENCHMARK = (("hallway", 1), ("office", 5), ("small_house", 1), ("willow", 5))
QUICK_BENCHMARK = (("hallway", 1),)
QUICK_MAX_PANORAMAS = 24
"""--quick's panorama budget per run (CI smoke test; the full hallway angle run takes 48)."""
BENCHMARK_ROBOTS = dict(DEFAULT_BENCHMARK)


def _positive_ints(values, what: str, count: int) -> list:
    """One value for every world, or one per world; CliError naming the problem."""
    try:
        numbers = [int(v) for v in values]
    except ValueError:
        raise CliError(f"{what} takes positive whole numbers, got {' '.join(values)}") from None
    if any(n < 1 for n in numbers):
        raise CliError(f"{what} takes positive whole numbers, got {' '.join(values)}")
    if len(numbers) not in (1, count):
        raise CliError(f"{what}: give one value or one per world ({count}), not {len(numbers)}")
    return numbers * count if len(numbers) == 1 else numbers


def _benchmark_worlds(args: argparse.Namespace):
    from server.evaluation.runs import WorldSpec

    defaults = QUICK_BENCHMARK if args.quick else DEFAULT_BENCHMARK
    names = args.worlds or [name for name, _ in defaults]
    n = len(names)
    labels = [Path(name).stem if Path(name).suffix else Path(name).name for name in names]
    if len(set(labels)) != n:
        raise CliError(f"--worlds names a world twice: {' '.join(names)}")
    if args.robots:
        robots = _positive_ints(args.robots, "--robots", n)
    else:
        robots = [BENCHMARK_ROBOTS.get(label, 1) for label in labels]
    if args.max_panoramas:
        caps = _positive_ints(args.max_panoramas, "--max-panoramas", n)
    else:
        caps = [QUICK_MAX_PANORAMAS if args.quick else None] * n
    specs = []
    for name, label, team, cap in zip(names, labels, robots, caps, strict=True):
        world = _load_world(name)
        if team > len(world.starts):
            raise CliError(
                f"world '{label}' has {len(world.starts)} default starts, not {team} (--robots)"
            )
        specs.append(WorldSpec(_world_source(name), label, team, cap))
    return specs


def _benchmark(args: argparse.Namespace) -> None:
    import shlex
    import time

    from tqdm import tqdm

    from server.evaluation.benchmark import run_benchmark
    from server.evaluation.benchmark_report import write_benchmark_report
    from server.evaluation.runs import NOT_RUN, START_JITTER_M, code_version

    seeds = (
        _positive_ints([args.seeds], "--seeds", 1)[0] if args.seeds else (1 if args.quick else 3)
    )
    jobs = _positive_ints([args.jobs], "--jobs", 1)[0] if args.jobs else (os.cpu_count() or 1)
    planners = args.planners or list(PLANNER_NAMES)
    if "augmented-frontier" in planners and "angle" not in planners:
        raise CliError("augmented-frontier needs angle in --planners (it matches its count)")
    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out} is a file, not a folder")
    worlds = _benchmark_worlds(args)
    code = code_version()
    total = len(worlds) * seeds * len(planners)
    _log(f"vantage: {total} runs on {jobs} processes -> {args.out}")
    started = time.perf_counter()
    with tqdm(total=total, unit="run", disable=args.quiet, desc="benchmark") as bar:

        def progress(done: dict) -> None:
            if done.get("error") == NOT_RUN:
                text = "not run (--report-only)"
            elif "error" in done:
                text = f"FAILED: {done['error']}"
            else:
                share = done["share_seen_under_threshold"]
                text = (
                    f"{done['panoramas']} panoramas, "
                    f"{'n/a' if share is None else f'{100 * share:.1f} %'} under 20 px, "
                    f"{done['wall_seconds']:.0f} s{' (reused)' if done.get('reused') else ''}"
                )
            bar.write(f"{done['world']} {done['planner']} seed {done['seed']}: {text}", sys.stderr)
            bar.update(1)

        try:
            summaries = run_benchmark(
                worlds, planners, seeds, args.out, jobs, progress, args.report_only
            )
        except ValueError as exc:
            raise CliError(str(exc)) from exc
    meta = {
        "command": shlex.join(["vantage", *args.argv]),
        "code": code,
        "worlds": [w.__dict__ for w in worlds],
        "planners": planners,
        "seeds": seeds,
        "jobs": jobs,
        "quick": args.quick,
        "report_only": args.report_only,
        "start_jitter_m": START_JITTER_M,
        "cpu_count": os.cpu_count(),
        "finished_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "wall_seconds": round(time.perf_counter() - started, 1),
    }
    try:
        doc = write_benchmark_report(summaries, args.out, meta, args.figures)
    except OSError as exc:
        raise CliError(f"cannot write the report to {args.out}: {exc}") from exc
    failed = sum("error" in s and s["error"] != NOT_RUN for s in summaries)
    not_run = sum(s.get("error") == NOT_RUN for s in summaries)
    missed = [c for c in doc["targets"] if not c["met"]]
    print(
        f"{len(summaries)} runs ({failed} failed"
        + (f", {not_run} not run" if not_run else "")
        + f") in {meta['wall_seconds']:.0f} s; "
        f"targets met {len(doc['targets']) - len(missed)}/{len(doc['targets'])}; "
        f"wrote {args.out / 'report.md'}"
    )


def _serve(args: argparse.Namespace) -> None:
    import uvicorn
    from pydantic import ValidationError

    from server.api.app import create_app
    from server.settings import Settings

    flags = {k: v for k, v in vars(args).items() if k in ("host", "port", "viser_port", "data_dir")}
    try:
        settings = Settings(**{k: v for k, v in flags.items() if v is not None})
    except ValidationError as exc:
        messages = (e["msg"].removeprefix("Value error, ") for e in exc.errors())
        raise CliError("; ".join(messages)) from None
    app = create_app(settings)
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        ws_max_size=settings.max_ws_message_bytes,
        timeout_graceful_shutdown=int(settings.shutdown_timeout_seconds),
        log_level="info",
    )
    server = uvicorn.Server(config)
    app.state.port = settings.port
    _log(f"vantage: http://{settings.host}:{settings.port}, data in {settings.data_dir}")
    server.run()


def _robot(args: argparse.Namespace) -> None:
    import asyncio

    from server.robots.client import RobotClient, SimulatedDriver

    if not args.sim:
        raise CliError("only --sim robots run from the command line; see examples/ for real ones")
    world = _load_world(args.world)
    driver = SimulatedDriver(
        world, args.panorama_width, time_scale=args.time_scale, seed=args.seed
    )
    token = args.token or os.environ.get("VANTAGE_ROBOT_TOKEN")
    if not token:
        raise CliError("give --token or set VANTAGE_ROBOT_TOKEN")
    api_key = args.api_key or os.environ.get("VANTAGE_ROBOT_API_KEY")
    client = RobotClient(args.server, token, driver, api_key=api_key)
    print(f"stopped: {asyncio.run(client.run())}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vantage", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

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
        type=_point,
        action="append",
        help="X,Y in metres, once per robot (default: the world's starts)",
    )
    explore.add_argument("--seed", type=int, default=0)
    explore.add_argument(
        "--match-panoramas",
        type=int,
        help="augmented-frontier: panorama count (default: the angle run's)",
    )
    explore.add_argument("--max-panoramas", type=int, help="stop after this many panoramas")
    images = explore.add_mutually_exclusive_group()
    images.add_argument(
        "--panorama-width",
        type=int,
        default=2048,
        help="stitched width in pixels (8229 is paper grade)",
    )
    images.add_argument("--no-images", action="store_true", help="skip rendering and stitching")
    explore.add_argument("--out", required=True, type=Path, help="output folder")
    explore.add_argument("--quiet", action="store_true", help="no progress bar")
    explore.set_defaults(run=_explore)

    bench = commands.add_parser("bench", help="engine benchmarks (see docs/benchmarks.md)")
    bench.add_argument("what", choices=["reward", "kernel", "incremental", "planner", "stitch"])
    bench.add_argument("--map", default=DEFAULT_BENCH_MAP, help="ROS map YAML or shipped map name")
    bench.add_argument("--start", type=_point, default=(0.33, -0.27), help="X,Y in metres")
    bench.add_argument("--known-radius", type=float, default=6.0, help="metres (reward, kernel)")
    bench.add_argument("--stride", type=int, default=1, help="pose stride in cells (reward)")
    bench.add_argument("--beams", type=int, default=360, help="beams per panorama (reward)")
    bench.add_argument(
        "--reference",
        action="store_true",
        help="also time the straightforward numba reward surface (reward)",
    )
    bench.add_argument("--count", type=int, default=2000, help="beams (kernel), repeats (planner)")
    bench.add_argument(
        "--panoramas",
        type=int,
        default=12,
        help="panoramas explored before measuring (incremental, planner)",
    )
    bench.add_argument("--candidate-stride", type=int, default=4, help="planner candidate stride")
    bench.add_argument("--world", default="hallway", help="world for the camera (stitch)")
    bench.add_argument("--repeats", type=int, default=5, help="timed repeats (stitch)")
    bench.add_argument("--json", action="store_true", help="print one JSON line last")
    bench.set_defaults(run=_bench)

    evaluate = commands.add_parser(
        "evaluate", help="score a captures.json with the image-quality metric (SPEC 1.6)"
    )
    evaluate.add_argument("--world", required=True, help="built-in name or YAML")
    evaluate.add_argument("--captures", required=True, type=Path, help="a captures.json (2.4)")
    evaluate.add_argument("--out", type=Path, help="folder (default: the captures file's)")
    evaluate.add_argument("--width", type=int, default=8229, help="panorama pixels per 360 deg")
    evaluate.add_argument("--threshold", type=float, default=20.0, help="pixels per decimetre")
    evaluate.add_argument("--max-range", type=float, help="metres; default: no limit")
    evaluate.add_argument("--json", action="store_true", help="also print the report as JSON")
    evaluate.set_defaults(run=_evaluate)

    benchmark = commands.add_parser(
        "benchmark", help="every planner on every world and seed; report.md (docs/results.md)"
    )
    benchmark.add_argument(
        "--worlds",
        nargs="+",
        help="built-in names or YAMLs "
        "(default: hallway office small_house willow; --quick: hallway)",
    )
    benchmark.add_argument(
        "--robots",
        nargs="+",
        help="one team size, or one per world (default 5 on office and willow, else 1)",
    )
    benchmark.add_argument("--seeds", help="seeds 0..N-1 per world and planner (default 3)")
    benchmark.add_argument(
        "--planners",
        nargs="+",
        choices=PLANNER_NAMES,
        help="default: all four",
    )
    benchmark.add_argument(
        "--max-panoramas",
        nargs="+",
        help="panorama budget per run, one or one per world (default: none)",
    )
    benchmark.add_argument("--jobs", help="processes (default: one per core)")
    benchmark.add_argument("--out", type=Path, default=Path("out/benchmark"), help="output folder")
    benchmark.add_argument("--figures", type=Path, help="figure folder (default OUT/figures)")
    benchmark.add_argument(
        "--quick",
        action="store_true",
        help="CI smoke test: hallway, 1 seed, at most 24 panoramas per run "
        "(unless --worlds/--seeds/--max-panoramas say otherwise)",
    )
    benchmark.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: report the finished runs in OUT, list the missing ones",
    )
    benchmark.add_argument("--quiet", action="store_true", help="no progress bar")
    benchmark.set_defaults(run=_benchmark)

    serve = commands.add_parser("serve", help="run the mission server (SPEC 2.5)")
    serve.add_argument("--host", help="bind address (default 127.0.0.1, VANTAGE_HOST)")
    serve.add_argument("--port", type=int, help="HTTP port (default 8000, VANTAGE_PORT)")
    serve.add_argument("--viser-port", type=int, help="viewer port (default 8080)")
    serve.add_argument("--data-dir", type=Path, help="database and blobs (default ./data)")
    serve.set_defaults(run=_serve)

    robot = commands.add_parser("robot", help="run one robot against a server")
    robot.add_argument("--sim", action="store_true", help="a simulated robot")
    robot.add_argument("--server", required=True, help="ws://HOST:PORT/api/robots/connect")
    robot.add_argument("--token", help="the robot's token (or VANTAGE_ROBOT_TOKEN)")
    robot.add_argument("--world", required=True, help="the mission's world (simulated robots)")
    robot.add_argument("--panorama-width", type=int, default=1024)
    robot.add_argument("--time-scale", type=float, default=0.0, help="sim driving time factor")
    robot.add_argument("--seed", type=int, default=0, help="depth noise seed (simulated robots)")
    robot.add_argument("--api-key", help="the server's API key, if it has one")
    robot.set_defaults(run=_robot)
    return parser


def _glue_negative_points(argv: list[str]) -> list[str]:
    """`--start -2,0` as `--start=-2,0`: argparse would take the leading '-' for an option."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] == "--start" and arg.startswith("-") and "," in arg:
            out[-1] = f"--start={arg}"
        else:
            out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_glue_negative_points(argv))
    args.argv = argv
    try:
        args.run(args)
    except CliError as exc:
        print(f"vantage: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
