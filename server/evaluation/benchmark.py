"""`vantage benchmark`: every planner on every world and seed, in a process pool (or on a
Ray cluster: server.evaluation.distributed).

A run is one (world, robots, planner, seed), run by server.evaluation.runs. Augmented
frontier depends on the angle run of the same world and seed (its panorama count, SPEC 1.5)
and on the frontier run (whose drive it reuses), so it is queued when both have finished;
the other runs are queued longest first.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path

from server.evaluation.runs import (
    AUGMENTED,
    NOT_RUN,
    RunSpec,
    WorldSpec,
    code_version,
    finished_only,
    run_safely,
    seeded_starts,
    world_of,
)
from server.explore.registry import BENCHMARK_PLANNERS
from server.explore.registry import PLANNERS as PLANNERS_BY_NAME

PARENT_CHECK_S = 1.0


def _init_worker(threads: int, parent: int) -> None:
    import numba

    import server.missions.simulation  # noqa: F401 - the code this worker runs, loaded now

    numba.set_num_threads(threads)
    code_version()
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _exit_with_parent(parent: int) -> None:
    """In a worker: end the process once the benchmark that started it is gone. A benchmark
    killed with SIGTERM or SIGKILL runs no clean-up, and its workers would otherwise go on
    with their runs for nobody; a run cut short is run again when the benchmark resumes."""
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)


class ProcessRuns:
    """The runs in a pool of `jobs` spawned processes on this machine (the default)."""

    def __init__(self, jobs: int):
        threads = max(1, (os.cpu_count() or 1) // jobs)
        self.pool = ProcessPoolExecutor(
            jobs,
            mp_context=get_context("spawn"),
            initializer=_init_worker,
            initargs=(threads, os.getpid()),
        )

    def __enter__(self) -> ProcessRuns:
        return self

    def __exit__(self, *exc) -> None:
        self.pool.shutdown()

    def submit(self, spec: RunSpec, root: Path) -> Future:
        """A Future of run_safely's summary; the run writes its folder under root itself."""
        return self.pool.submit(run_safely, spec, root)


def options_for(planner: str, options: dict) -> tuple[tuple[str, object], ...]:
    """Of the options set for a benchmark, those the planner reads, in a stable order."""
    reads = PLANNERS_BY_NAME[planner].option_names
    return tuple(sorted((name, value) for name, value in options.items() if name in reads))


def first_runs(worlds, planners, seeds: int, options: dict | None = None) -> list[RunSpec]:
    """Every run that does not wait for another, longest first (augmented waits for angle).
    options: planner options set for every planner that reads them."""
    runs = []
    for spec in worlds:
        world = world_of(spec.world)
        size = world.free_area_m2 * (1 + 0.3 * (spec.robots - 1))
        if spec.max_panoramas is not None:
            size = min(size, 10.0 * spec.max_panoramas)
        for seed in range(seeds):
            starts = seeded_starts(world, spec.robots, seed)
            for planner in planners:
                if planner != AUGMENTED:
                    cost = size * PLANNERS_BY_NAME[planner].run_cost
                    own = options_for(planner, options or {})
                    runs.append((cost, RunSpec(spec, planner, seed, starts, options=own)))
    runs.sort(key=lambda item: -item[0])
    return [run for _, run in runs]


def follow_up(
    done: dict, runs_by_key: dict, planners, finished: dict, options: dict | None = None
) -> RunSpec | None:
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
    own = options_for(AUGMENTED, options or {})
    return RunSpec(angle.world, AUGMENTED, angle.seed, angle.starts, count, own)


def run_benchmark(
    worlds: list[WorldSpec],
    planners=BENCHMARK_PLANNERS,
    seeds: int = 3,
    root: Path = Path("out/benchmark"),
    jobs: int | None = None,
    progress: Callable[[dict], None] | None = None,
    report_only: bool = False,
    runner: Callable[[int], ProcessRuns] | None = None,
    options: dict | None = None,
) -> list[dict]:
    """Run everything, jobs processes at a time (1: in this process); summaries in order
    of completion. progress is called once per finished run. report_only runs nothing:
    it collects the finished runs and marks the others NOT_RUN. runner(jobs) makes what
    runs them when jobs > 1: a ProcessRuns by default, distributed.RayRuns for a cluster
    (anything whose submit(spec, root) gives a Future of the summary, folder written).
    options: planner options (name -> value) for every planner that reads them."""
    if AUGMENTED in planners and "angle" not in planners:
        raise ValueError("augmented-frontier needs the angle planner (for its panorama count)")
    jobs = jobs or os.cpu_count() or 1
    queue = first_runs(worlds, planners, seeds, options)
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
        return follow_up(done, by_key, planners, counts, options)

    if (jobs == 1 and runner is None) or report_only:
        while queue:
            spec = queue.pop(0)
            done = finished_only(spec, root) if report_only else run_safely(spec, root)
            extra = finished(done)
            if done.get("error") == NOT_RUN and spec.planner == "angle" and AUGMENTED in planners:
                finished({**done, "planner": AUGMENTED, "settings": None})
            if extra is not None:
                queue.append(extra)
        return summaries
    with (runner or ProcessRuns)(jobs) as runs:
        pending: set[Future] = {runs.submit(run, root) for run in queue}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                extra = finished(future.result())
                if extra is not None:
                    pending.add(runs.submit(extra, root))
    return summaries
