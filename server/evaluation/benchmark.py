"""`vantage benchmark`: every planner on every world and seed, in a process pool.

A run is one (world, robots, planner, seed). Augmented frontier depends on the angle run of
the same world and seed (its panorama count, SPEC 1.5), so it is queued when that angle run
finishes; the other runs are queued longest first. Each run writes the `vantage explore`
files and the `vantage evaluate` report into its own folder; a folder that already holds a
finished run of the same settings is reused, so an interrupted benchmark resumes.

What a seed varies: seed 0 starts the robots at the world's default starts (what
`vantage explore` does); seed k >= 1 moves each start by a random offset of at most
START_JITTER_M (uniform over the disc, numpy's generator seeded by k), redrawn until the
starts pass the same checks as `--start`. The seed is also the simulation's seed, which only
changes the depth noise of rendered frames; the benchmark renders none (the scores need
capture poses only, and the planning scans are then exact), so the start offsets are what
makes seeds differ.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import cache
from multiprocessing import get_context
from pathlib import Path

import numpy as np

START_JITTER_M = 0.5
"""Largest distance a seed >= 1 moves a start, metres."""
JITTER_TRIES = 500
PLANNERS = ("angle", "occupancy", "frontier", "augmented-frontier")
AUGMENTED = "augmented-frontier"
# Rough relative cost of a run, for queueing the longest first (measured, docs/results.md).
PLANNER_COST = {"angle": 1.0, "occupancy": 1.0, "frontier": 0.15, AUGMENTED: 0.2}


@dataclass(frozen=True)
class WorldSpec:
    """One world of the benchmark: how to load it, its team size and an optional budget."""

    world: str
    """Built-in name or map_server YAML path (what `load_world` takes)."""
    label: str
    """Short name for tables and folders, e.g. "willow"."""
    robots: int = 1
    max_panoramas: int | None = None
    """Panorama budget of every run on this world; None runs to the planner's own stop."""

    @property
    def key(self) -> str:
        return f"{self.label}-{self.robots}r"


@dataclass(frozen=True)
class RunSpec:
    """One simulated mission and its evaluation."""

    world: WorldSpec
    planner: str
    seed: int
    starts: tuple[tuple[float, float], ...]
    match_panoramas: int | None = None
    """Augmented frontier only: the angle run's panorama count."""

    def folder(self, root: Path) -> Path:
        return root / "runs" / self.world.key / self.planner / f"seed{self.seed}"

    def settings(self) -> dict:
        """What a finished folder must have been made with to be reused."""
        return {
            "world": self.world.world,
            "robots": self.world.robots,
            "planner": self.planner,
            "seed": self.seed,
            "starts": [list(s) for s in self.starts],
            "max_panoramas": self.world.max_panoramas,
            "match_panoramas": self.match_panoramas,
        }


def seeded_starts(world, robots: int, seed: int, jitter_m: float = START_JITTER_M):
    """The robots' starts for a seed: the defaults for 0, else each default moved by a
    random offset within jitter_m, redrawn until `check_starts` accepts the team."""
    from server.worlds.world import WorldError, check_starts

    defaults = [tuple(map(float, s)) for s in world.starts[:robots]]
    if len(defaults) < robots:
        raise ValueError(
            f"world '{world.name}' has {len(world.starts)} default starts, not {robots}"
        )
    if seed == 0:
        return tuple(defaults)
    rng = np.random.default_rng(seed)
    chosen: list[tuple[float, float]] = []
    for x, y in defaults:
        for _ in range(JITTER_TRIES):
            r = jitter_m * math.sqrt(rng.uniform())
            a = rng.uniform(0.0, 2.0 * math.pi)
            candidate = (round(x + r * math.cos(a), 3), round(y + r * math.sin(a), 3))
            try:
                check_starts(world, [*chosen, candidate])
            except WorldError:
                continue
            chosen.append(candidate)
            break
        else:
            chosen.append((x, y))  # nowhere usable nearby: keep the default
    return tuple(chosen)


@cache
def code_version() -> str | None:
    """The git commit at this process's first call, "+changes" when server/ then had
    uncommitted edits: the code a run used (imports happen when a worker starts)."""
    import subprocess

    repo = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "server"],
            cwd=repo,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return None
    return (commit + ("+changes" if dirty else "")) or None


_WORLDS: dict[str, object] = {}


def _world(text: str):
    if text not in _WORLDS:
        from server.worlds.world import load_world

        _WORLDS[text] = load_world(text)
    return _WORLDS[text]


def _finished(spec: RunSpec, folder: Path) -> dict | None:
    try:
        done = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return done if done.get("settings") == spec.settings() else None


def _explored(spec: RunSpec, folder: Path, world_name: str) -> tuple[dict, dict] | None:
    """(captures doc, metrics) of a `vantage explore` run in folder made with spec's
    settings, e.g. one started by hand before the benchmark; None if there is none."""
    from server.missions.simulation import BUDGET_REACHED

    try:
        doc = json.loads((folder / "captures.json").read_text())
        metrics = json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    same = (
        doc.get("world") == world_name
        and doc.get("planner") == spec.planner
        and doc.get("seed") == spec.seed
        and np.allclose(doc.get("start", []), spec.starts, atol=1e-6)
        and metrics.get("matched_panoramas") == spec.match_panoramas
    )
    cap = spec.world.max_panoramas
    capped = metrics.get("termination") == BUDGET_REACHED
    if cap is None:
        same = same and not capped
    else:
        same = (
            same
            and metrics.get("panoramas", 0) <= cap
            and (not capped or metrics["panoramas"] == cap)
        )
    return (doc, metrics) if same else None


DRIVE_FILE = "drive.json"
"""A frontier run's robot paths, so augmented frontier of the same seed need not drive again."""


def _frontier_spec(spec: RunSpec) -> RunSpec:
    return RunSpec(spec.world, "frontier", spec.seed, spec.starts)


def _write_drive(spec: RunSpec, result, folder: Path) -> None:
    robots = [
        {"index": r.index, "xy": list(r.xy), "t": r.t, "travelled_m": r.travelled_m,
         "trajectory": [list(p) for p in r.trajectory]}
        for r in result.robots
    ]  # fmt: skip
    drive = {
        "settings": spec.settings(),
        "robots": robots,
        "panoramas": len(result.captures),
        "termination": result.termination,
        "bytes_shared": result.bytes_shared,
        "messages": result.messages,
        "wall_seconds": result.wall_seconds,
    }
    (folder / DRIVE_FILE).write_text(json.dumps(drive))


def _read_drive(spec: RunSpec, folder: Path, world, options):
    """(MissionResult with the robots' paths, what `augment` reads; panoramas) of the frontier
    run of spec's world and seed, or None when that run has not left its drive file."""
    from server.explore.grid import AngleGrid
    from server.explore.planners import grid_layers
    from server.missions.simulation import MissionResult, RobotState

    try:
        drive = json.loads((folder / DRIVE_FILE).read_text())
    except (OSError, ValueError):
        return None
    if drive.get("settings") != _frontier_spec(spec).settings():
        return None
    robots = [
        RobotState(r["index"], tuple(r["xy"]), None, None, t=r["t"], travelled_m=r["travelled_m"],
                   trajectory=[tuple(p) for p in r["trajectory"]])
        for r in drive["robots"]
    ]  # fmt: skip
    team = AngleGrid(world.geometry, grid_layers("frontier"))
    result = MissionResult(
        world, options, list(spec.starts), [], [], [], team, robots, drive["termination"],
        drive["bytes_shared"], drive["messages"], drive["wall_seconds"],
    )  # fmt: skip
    return result, drive["panoramas"]


def _explore(spec: RunSpec, world, folder: Path) -> tuple[dict, dict]:
    """Run the mission and write the `vantage explore` files; (captures doc, metrics).
    Augmented frontier reuses the frontier run's drive when that run left one."""
    from server.missions.outputs import captures_document, write_outputs
    from server.missions.sensing import SimulatedSensor
    from server.missions.simulation import SimOptions, SimulatedMission, augment

    options = SimOptions(
        planner=spec.planner,
        robots=spec.world.robots,
        starts=spec.starts,
        seed=spec.seed,
        max_panoramas=spec.world.max_panoramas,
        panorama_width=None,
    )
    extra = {}
    reused = None
    if spec.planner == AUGMENTED:
        frontier_folder = folder.parent.parent / "frontier" / folder.name
        reused = _read_drive(spec, frontier_folder, world, options)
    if reused is not None:
        result, frontier_panoramas = reused
    else:
        result = SimulatedMission(world, options).run()  # augmented: the frontier drive
        frontier_panoramas = len(result.captures)
    if spec.planner == AUGMENTED:
        extra = {
            "matched_panoramas": spec.match_panoramas,
            "frontier_panoramas": frontier_panoramas,
            "frontier_drive_reused": reused is not None,
        }
        sensor = SimulatedSensor(world, options.camera, None, seed=spec.seed)
        result = augment(result, spec.match_panoramas, sensor)
    folder.mkdir(parents=True, exist_ok=True)
    if spec.planner == "frontier":
        _write_drive(spec, result, folder)
    metrics = write_outputs(result, folder, extra)
    return captures_document(result), metrics


def run_one(spec: RunSpec, root: Path) -> dict:
    """Run (or reuse) one mission, write its files and report, return its summary."""
    from server.evaluation.report import write_evaluation

    folder = spec.folder(root)
    done = _finished(spec, folder)
    if done is not None:
        return {**done, "reused": True}
    started = time.perf_counter()
    world = _world(spec.world.world)
    explored = _explored(spec, folder, world.name)
    reused = explored is not None
    doc, metrics = explored if reused else _explore(spec, world, folder)
    report = write_evaluation(world, doc, folder)
    summary = {
        "settings": spec.settings(),
        "code": code_version(),
        "world": spec.world.label,
        "robots": spec.world.robots,
        "planner": spec.planner,
        "seed": spec.seed,
        "starts": [list(s) for s in spec.starts],
        "panoramas": metrics["panoramas"],
        "area_known_m2": metrics["area_covered_m2"],
        "reachable_free_m2": metrics["reachable_free_m2"],
        "area_line_of_sight_m2": report["area_covered_m2"],
        "path_length_m": round(sum(metrics["path_length_m"]), 2),
        "sim_seconds": metrics["sim_seconds"],
        "termination": metrics["termination"],
        "segments": report["segments"],
        "segments_seen": report["segments_seen"],
        "share_seen_under_threshold": report["share_seen_under_threshold"],
        "share_all_unseen_or_under": report["share_all_unseen_or_under"],
        "histogram_edges_px": report["histogram_edges_px"],
        "histogram_counts": report["histogram_counts"],
        "well_imaged_per_panorama": report["efficiency"]["well_imaged_segments_per_panorama"],
        "matched_panoramas": metrics.get("matched_panoramas"),
        "frontier_panoramas": metrics.get("frontier_panoramas"),
        "mission_wall_seconds": metrics["wall_seconds"],
        "wall_seconds": round(time.perf_counter() - started, 2)
        + (metrics["wall_seconds"] if reused else 0.0),
    }
    (folder / "summary.json").write_text(json.dumps(summary, indent=1))
    return {**summary, "reused": reused}


def _run_safely(spec: RunSpec, root: Path) -> dict:
    """run_one, with a failure reported as a summary rather than ending the benchmark."""
    try:
        return run_one(spec, root)
    except Exception as exc:  # a failed run is reported in the tables, not raised
        return {
            "settings": spec.settings(),
            "world": spec.world.label,
            "robots": spec.world.robots,
            "planner": spec.planner,
            "seed": spec.seed,
            "error": f"{type(exc).__name__}: {exc}",
        }


NOT_RUN = "not run: no finished run with these settings in the output folder"


def _finished_only(spec: RunSpec, root: Path) -> dict:
    """A finished run's summary, or a NOT_RUN entry: the report-only mode's "run"."""
    done = _finished(spec, spec.folder(root))
    if done is not None:
        return {**done, "reused": True}
    return {
        "settings": spec.settings(),
        "world": spec.world.label,
        "robots": spec.world.robots,
        "planner": spec.planner,
        "seed": spec.seed,
        "error": NOT_RUN,
    }


def _init_worker(threads: int) -> None:
    import numba

    import server.missions.simulation  # noqa: F401 - the code this worker runs, loaded now

    numba.set_num_threads(threads)
    code_version()


def first_runs(worlds, planners, seeds: int) -> list[RunSpec]:
    """Every run that does not wait for another, longest first (augmented waits for angle)."""
    runs = []
    for spec in worlds:
        world = _world(spec.world)
        size = world.free_area_m2 * (1 + 0.3 * (spec.robots - 1))
        if spec.max_panoramas is not None:
            size = min(size, 10.0 * spec.max_panoramas)
        for seed in range(seeds):
            starts = seeded_starts(world, spec.robots, seed)
            for planner in planners:
                if planner != AUGMENTED:
                    runs.append(
                        (size * PLANNER_COST[planner], RunSpec(spec, planner, seed, starts))
                    )
    runs.sort(key=lambda item: -item[0])
    return [run for _, run in runs]


def follow_up(done: dict, runs_by_key: dict, planners, finished: dict) -> RunSpec | None:
    """The augmented-frontier run that done unlocks: its count is the angle run's, and it
    waits for the frontier run of the same seed too (when that is planned) to reuse its
    drive. finished: {(world, robots, seed, planner): panoramas or None if it failed} of
    the runs done so far, done's included."""
    if AUGMENTED not in planners or done.get("planner") not in ("angle", "frontier"):
        return None
    key = (done["world"], done["robots"], done["seed"])
    needed = ["angle", "frontier"] if "frontier" in planners else ["angle"]
    if any((*key, p) not in finished for p in needed):
        return None
    angle = runs_by_key.get((done["world"], done["robots"], "angle", done["seed"]))
    count = finished[(*key, "angle")]
    if angle is None or count is None:
        return None  # the angle run failed: there is no count to match
    return RunSpec(angle.world, AUGMENTED, angle.seed, angle.starts, count)


def run_benchmark(
    worlds: list[WorldSpec],
    planners=PLANNERS,
    seeds: int = 3,
    root: Path = Path("out/benchmark"),
    jobs: int | None = None,
    progress: Callable[[dict], None] | None = None,
    report_only: bool = False,
) -> list[dict]:
    """Run everything, jobs processes at a time (1: in this process); summaries in order
    of completion. progress is called once per finished run. report_only runs nothing:
    it collects the finished runs and marks the others NOT_RUN."""
    if AUGMENTED in planners and "angle" not in planners:
        raise ValueError("augmented-frontier needs the angle planner (for its panorama count)")
    jobs = jobs or os.cpu_count() or 1
    queue = first_runs(worlds, planners, seeds)
    by_key = {(r.world.label, r.world.robots, r.planner, r.seed): r for r in queue}
    summaries: list[dict] = []

    counts: dict = {}  # (world, robots, seed, planner) -> panoramas (None if it failed)

    def finished(done: dict) -> RunSpec | None:
        summaries.append(done)
        counts[(done["world"], done["robots"], done["seed"], done["planner"])] = (
            None if "error" in done else done["panoramas"]
        )
        if progress:
            progress(done)
        return follow_up(done, by_key, planners, counts)

    if jobs == 1 or report_only:
        while queue:
            spec = queue.pop(0)
            done = _finished_only(spec, root) if report_only else _run_safely(spec, root)
            extra = finished(done)
            if done.get("error") == NOT_RUN and spec.planner == "angle" and AUGMENTED in planners:
                finished({**done, "planner": AUGMENTED, "settings": None})
            if extra is not None:
                queue.append(extra)
        return summaries
    threads = max(1, (os.cpu_count() or 1) // jobs)
    with ProcessPoolExecutor(
        jobs, mp_context=get_context("spawn"), initializer=_init_worker, initargs=(threads,)
    ) as pool:
        pending: set[Future] = {pool.submit(_run_safely, run, root) for run in queue}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                extra = finished(future.result())
                if extra is not None:
                    pending.add(pool.submit(_run_safely, extra, root))
    return summaries
