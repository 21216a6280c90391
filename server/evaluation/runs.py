"""One benchmark run: a simulated mission on a world, its files and its evaluation.

A run folder that already holds a finished run of the same settings is reused (its quality
curves computed from its captures.json if it predates them), and so is a `vantage explore`
run made by hand with the same world, planner, seed and starts.

The quality curve of a run is the blind-spot share after its first k captures in time order:
the team's state at mission time t is the captures made at or before t.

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
import time
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np

START_JITTER_M = 0.5
"""Largest distance a seed >= 1 moves a start, metres."""
JITTER_TRIES = 500
AUGMENTED = "augmented-frontier"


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
    options: tuple[tuple[str, object], ...] = ()
    """Planner options set for this run (`vantage benchmark --set`), over the planner's
    defaults; only options the planner reads (PlannerSpec.option_names)."""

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
            "planner_options": self.planner_options(),
        }

    def made_it(self, made: dict | None) -> bool:
        """Whether a folder whose summary records `made` settings was made with these. An
        option added after it was made counts at its default, as for a stored mission,
        unless missions.parameters.PREDATED says the run had another value; settings that
        record no planner options predate them all, and are not these."""
        from server.missions.parameters import PREDATED

        current = self.settings()
        if not isinstance(made, dict) or "planner_options" not in made:
            return made == current
        ran = current["planner_options"]
        ran = {**ran, **{k: v for k, v in PREDATED.items() if k in ran}, **made["planner_options"]}
        return {**made, "planner_options": ran} == current

    def planner_options(self) -> dict:
        """The scalar options the planner ran with (its defaults and `options`), so a run
        made before a default changed is made again."""
        from server.explore.registry import planner_spec
        from server.missions.parameters import options_document

        spec = planner_spec(self.planner)
        stored = options_document(spec.options(**dict(self.options)))
        return {n: stored[n] for n in spec.option_names if n in stored}


def stored_runs(root: Path, planners: tuple[str, ...]) -> list[tuple[Path, dict]]:
    """(run folder, summary) of the finished runs of these planners in a benchmark folder
    (RunSpec.folder's layout); runs that failed are left out."""
    found = []
    for planner in planners:
        for path in sorted(root.glob(f"runs/*/{planner}/seed*/summary.json")):
            summary = json.loads(path.read_text())
            if "error" not in summary:
                found.append((path.parent, summary))
    return found


def stored_summaries(root: Path, planners: tuple[str, ...]) -> list[dict]:
    """The summaries of stored_runs."""
    return [summary for _, summary in stored_runs(root, planners)]


def one_robot_pairs(root: Path) -> list[tuple[Path, dict, dict]]:
    """(angle run folder, angle summary, frontier summary) for every seed of every one-robot
    world of a benchmark folder where both planners finished, in stored_runs' order."""
    runs = [(path, s) for path, s in stored_runs(root, ("angle", "frontier")) if s["robots"] == 1]
    frontier = {(s["world"], s["seed"]): s for _, s in runs if s["planner"] == "frontier"}
    return [
        (path, s, frontier[s["world"], s["seed"]])
        for path, s in runs
        if s["planner"] == "angle" and (s["world"], s["seed"]) in frontier
    ]


def run_again(summary: dict):
    """The MissionResult of a stored run's mission taken again as the benchmark took it (its
    world, team, starts, seed, budget and planner options; no images), for the example
    scripts that need its decisions or its final map. RuntimeError if it does not take the
    stored run's panoramas, as when the folder was made by other code."""
    from server.missions.parameters import planner_options
    from server.missions.simulation import SimOptions, SimulatedMission

    settings = summary["settings"]
    options = SimOptions(
        planner=summary["planner"],
        robots=summary["robots"],
        starts=tuple(tuple(s) for s in summary["starts"]),
        seed=summary["seed"],
        max_panoramas=settings.get("max_panoramas"),
        panorama_width=None,
    )
    options = replace(options, planner_options=planner_options(settings, summary["planner"]))
    result = SimulatedMission(world_of(settings["world"]), options).run()
    if len(result.captures) != summary["panoramas"]:
        raise RuntimeError(
            f"{summary['world']} seed {summary['seed']} ran again took {len(result.captures)} "
            f"panoramas, the folder's run {summary['panoramas']}: made by other code?"
        )
    return result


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


def world_of(text: str):
    """A world by what load_world takes, loaded once per process."""
    if text not in _WORLDS:
        from server.worlds.world import load_world

        _WORLDS[text] = load_world(text)
    return _WORLDS[text]


def serve_world(text: str, world) -> None:
    """Make world_of(text) return world: a worker that received a YAML world's files in
    another folder loads them there and runs under the caller's name for them."""
    _WORLDS[text] = world


def _with_curves(spec: RunSpec, folder: Path, done: dict) -> dict:
    """A finished run's summary from before the curves, with them added from its
    captures.json (and saved); OSError or ValueError if that file is gone or bad."""
    from server.evaluation.report import curve_fields

    doc = json.loads((folder / "captures.json").read_text())
    done = {**done, **curve_fields(world_of(spec.world.world), doc, done["sim_seconds"])}
    (folder / "summary.json").write_text(json.dumps(done, indent=1))
    return done


def _finished(spec: RunSpec, folder: Path) -> dict | None:
    """The summary of a finished run of spec's settings in folder (its curves added if it
    predates them), or None: then the run is made again."""
    try:
        done = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not spec.made_it(done.get("settings")):
        return None
    if "curve_all" in done:
        return done
    try:
        return _with_curves(spec, folder, done)
    except (OSError, ValueError, KeyError):
        return None


def _explored(spec: RunSpec, folder: Path, world_name: str) -> tuple[dict, dict] | None:
    """(captures doc, metrics) of a `vantage explore` run in folder made with spec's
    settings, e.g. one started by hand before the benchmark; None if there is none. Not the
    files of a benchmark run made with other settings (its summary says so), nor for a run
    with planner options set (a hand-made run's files do not record them)."""
    from server.missions.core import BUDGET_REACHED

    try:
        made = json.loads((folder / "summary.json").read_text()).get("settings")
    except (OSError, ValueError, AttributeError):
        made = None
    if spec.options or (made is not None and not spec.made_it(made)):
        return None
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
    return RunSpec(spec.world, "frontier", spec.seed, spec.starts, options=spec.options)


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
    from server.explore.registry import grid_layers
    from server.missions.simulation import MissionResult, RobotState

    try:
        drive = json.loads((folder / DRIVE_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not _frontier_spec(spec).made_it(drive.get("settings")):
        return None
    robots = [
        RobotState(r["index"], tuple(r["xy"]), None, t=r["t"], travelled_m=r["travelled_m"],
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
    from server.missions.simulation import SimOptions, SimulatedMission, augment
    from server.robots.sensing import SimulatedSensor

    options = SimOptions(
        planner=spec.planner,
        robots=spec.world.robots,
        starts=spec.starts,
        seed=spec.seed,
        max_panoramas=spec.world.max_panoramas,
        panorama_width=None,
    )
    if spec.options:
        planner_options = replace(options.planner_options, **dict(spec.options))
        options = replace(options, planner_options=planner_options)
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
    metrics = write_outputs(result, folder, extra, quality=False)  # run_one scores it
    return captures_document(result), metrics


def run_one(spec: RunSpec, root: Path) -> dict:
    """Run (or reuse) one mission, write its files and report, return its summary."""
    from server.evaluation.report import curve_fields, write_evaluation

    folder = spec.folder(root)
    done = _finished(spec, folder)
    if done is not None:
        return {**done, "reused": True}
    started = time.perf_counter()
    world = world_of(spec.world.world)
    explored = _explored(spec, folder, world.name)
    reused = explored is not None
    doc, metrics = explored if reused else _explore(spec, world, folder)
    report = write_evaluation(world, doc, folder)
    curves = curve_fields(world, doc, metrics["sim_seconds"])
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
        **curves,
    }
    (folder / "summary.json").write_text(json.dumps(summary, indent=1))
    return {**summary, "reused": reused}


def not_done(spec: RunSpec, error: str) -> dict:
    """The summary of a run that has no results: what it was and why."""
    return {
        "settings": spec.settings(),
        "world": spec.world.label,
        "robots": spec.world.robots,
        "planner": spec.planner,
        "seed": spec.seed,
        "error": error,
    }


def run_safely(spec: RunSpec, root: Path) -> dict:
    """run_one, with a failure reported as a summary rather than ending the benchmark."""
    try:
        return run_one(spec, root)
    except Exception as exc:  # a failed run is reported in the tables, not raised
        return not_done(spec, f"{type(exc).__name__}: {exc}")


NOT_RUN = "not run: no finished run with these settings in the output folder"


def finished_only(spec: RunSpec, root: Path) -> dict:
    """A finished run's summary, or a NOT_RUN entry: the report-only mode's "run"."""
    done = _finished(spec, spec.folder(root))
    return not_done(spec, NOT_RUN) if done is None else {**done, "reused": True}
