"""`vantage benchmark`: every planner on every world and seed, in parallel, and the report
(docs/results.md)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from server.cli.common import CliError, log, resolve_world, world_source
from server.explore.registry import BENCHMARK_PLANNERS, PLANNER_NAMES

DEFAULT_BENCHMARK = (("hallway", 1), ("office", 5), ("small_house", 1), ("willow", 5))
GENERATED = "generated"
"""A --worlds name for the benchmark's 10 generated floor plans (server/worlds/generate.py),
written into OUT/worlds; the default benchmark runs them after the four named worlds."""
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
    names = args.worlds or [name for name, _ in defaults] + ([] if args.quick else [GENERATED])
    names = _expand_generated(names, args.out / "worlds")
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
        world = resolve_world(name)
        if team > len(world.starts):
            raise CliError(
                f"world '{label}' has {len(world.starts)} default starts, not {team} (--robots)"
            )
        specs.append(WorldSpec(world_source(name), label, team, cap))
    return specs


def _expand_generated(names: list[str], folder: Path) -> list[str]:
    """names with GENERATED replaced by the generated plans' YAML paths (written if needed)."""
    if GENERATED not in names:
        return names
    from server.worlds.generate import generated_set

    try:
        plans = [str(path) for path in generated_set(folder)]
    except OSError as exc:
        raise CliError(f"cannot write the generated plans to {folder}: {exc}") from exc
    out = []
    for name in names:
        out.extend(plans if name == GENERATED else [name])
    return out


def _planner_options(settings: list[str], planners: list[str]) -> dict:
    """--set NAME=VALUE ... as {name: value}; CliError for an unknown option, a bad value, or
    one that no benchmarked planner reads."""
    from dataclasses import replace

    from server.evaluation.benchmark import options_for
    from server.explore.registry import planner_spec
    from server.missions.parameters import parse_option

    options = {}
    for text in settings:
        try:
            name, value = parse_option(text)
        except ValueError as exc:
            raise CliError(f"--set: {exc}") from None
        options[name] = value
    read = set()
    for planner in planners:
        own = dict(options_for(planner, options))
        read |= own.keys()
        try:
            replace(planner_spec(planner).options(), **own)
        except ValueError as exc:
            raise CliError(f"--set: {exc}") from None
    unread = sorted(options.keys() - read)
    if unread:
        raise CliError(f"--set {unread[0]}: none of the planners {' '.join(planners)} reads it")
    return options


def _run_line(done: dict) -> str:
    """One finished (or failed, or skipped) run as a progress line."""
    from server.evaluation.runs import NOT_RUN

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
    return f"{done['world']} {done['planner']} seed {done['seed']}: {text}"


def _runner(ray: str | None):
    """None (the process pool) without --ray, else what makes the Ray runner for `jobs`:
    a local cluster for a bare --ray, the cluster at ADDRESS otherwise."""
    if ray is None:
        return None
    from functools import partial

    from server.evaluation.distributed import NOT_INSTALLED, RayRuns

    try:
        import ray as _ray  # noqa: F401 - a missing extra is named before anything runs
    except ImportError:
        raise CliError(NOT_INSTALLED) from None
    return partial(RayRuns, ray or None)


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
    planners = args.planners or list(BENCHMARK_PLANNERS)
    if "augmented-frontier" in planners and "angle" not in planners:
        raise CliError("augmented-frontier needs angle in --planners (it matches its count)")
    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out} is a file, not a folder")
    if args.figures is not None and args.figures.exists() and not args.figures.is_dir():
        raise CliError(f"--figures {args.figures} is a file, not a folder")
    options = _planner_options(args.set or [], planners)
    worlds = _benchmark_worlds(args)
    runner, where = _runner(args.ray), f"{jobs} processes"
    if runner is not None:
        where = f"the Ray cluster at {args.ray}" if args.ray else f"a local Ray cluster of {jobs}"
    code = code_version()
    total = len(worlds) * seeds * len(planners)
    log(f"vantage: {total} runs on {where} -> {args.out}")
    started = time.perf_counter()
    with tqdm(total=total, unit="run", disable=args.quiet, desc="benchmark") as bar:

        def progress(done: dict) -> None:
            bar.write(_run_line(done), sys.stderr)
            bar.update(1)

        from server.evaluation.distributed import ClusterError

        try:
            summaries = run_benchmark(
                worlds, planners, seeds, args.out, jobs, progress, args.report_only, runner,
                options,
            )  # fmt: skip
        except (ValueError, ClusterError) as exc:
            raise CliError(str(exc)) from exc
    meta = {
        "command": shlex.join(["vantage", *args.argv]),
        "code": code,
        "worlds": [w.__dict__ for w in worlds],
        "planners": planners,
        "planner_options": options,
        "seeds": seeds,
        "jobs": jobs,
        "runner": "processes" if runner is None else f"ray {args.ray or 'local'}",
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


def add_benchmark(commands) -> None:
    benchmark = commands.add_parser(
        "benchmark", help="every planner on every world and seed; report.md (docs/results.md)"
    )
    benchmark.add_argument(
        "--worlds",
        nargs="+",
        help="built-in names, YAMLs, or 'generated' for the 10 generated plans "
        "(default: hallway office small_house willow generated; --quick: hallway)",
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
        help=f"default: {' '.join(BENCHMARK_PLANNERS)}",
    )
    benchmark.add_argument(
        "--max-panoramas",
        nargs="+",
        help="panorama budget per run, one or one per world (default: none)",
    )
    benchmark.add_argument(
        "--jobs", help="processes, or a local Ray cluster's CPUs (default: one per core)"
    )
    benchmark.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run the runs as tasks on a Ray cluster (pip install 'vantage[distributed]'): "
        "a new local one without ADDRESS, else e.g. auto or ray://head:10001 "
        "(docs/distributed.md); folders and report are written here as without it",
    )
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
    benchmark.add_argument(
        "--set",
        nargs="+",
        metavar="NAME=VALUE",
        help="planner options (server/explore/decision.py) for every planner that reads them, "
        "e.g. --set refine_reward=75 beam_subset=independent; a run is reused only if made "
        "with the same, so give a sweep its own --out",
    )
    benchmark.add_argument("--quiet", action="store_true", help="no progress bar")
    benchmark.set_defaults(run=_benchmark)
