"""05: would a bar on the best refining view's lift stop the refinement where it pays little?

When the default planner refines, it scores the refine_pool best views by how many known
wall segments under 20 px each would image at 20 px or more (its lift, read off the team's
own map: server/missions/quality_map.py). The rule tried here: refining stops once no view
in the pool lifts at least BAR segments, counted two ways:

- "map": the lift the planner ranks by (the map's 10 cm pieces, each held to 20 px);
- "decimetre": each piece stretched to 10 cm about its centre, so a 5 cm fragment of a
  wall (half the map's pieces are fragments) needs the view a 10 cm segment needs.

A stop rule changes no decision before it stops, and for one robot the first k captures
of a run are exactly the run capped at k (docs/results.md, "Quality curves"). So each world
and seed runs once, with the default planner, recording each refining decision's best
lift; the run each bar would give is that run cut at its first refining decision whose
best lift is under the bar. The end targets are scored on the cut runs against the
frontier and occupancy runs of --bench folders. Augmented frontier is left out: it is
matched to the angle run's panoramas, so the benchmark would run it again.

    python examples/05_refine_lift_bar.py --bench out/full out/held \\
        --worlds hallway small_house out/full/worlds/*.yaml out/gen3/*.yaml out/gen5/*.yaml

A first JSON line with the default's counts; then, per lift and bar, a line for each world
whose targets differ from the default's and one with the counts over all worlds (targets
met, the worlds over the panorama bound, the mean panoramas and seen share). One-robot
worlds only; nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from server.evaluation.metric import SEGMENT_M, WallSegments, segment_pixels, segments_reaching
from server.evaluation.report import curve_fields
from server.evaluation.runs import seeded_starts, world_of
from server.missions.outputs import captures_document
from server.missions.simulation import SimOptions, SimulatedMission

LIFTS = ("map", "decimetre")
TARGETS = ("panoramas <= 2 x frontier's", "seen <= 0.7 x frontier's", "seen < occupancy's")


def decimetre_pieces(segments: WallSegments) -> WallSegments:
    """Each piece stretched (or kept) to SEGMENT_M about its centre, on its own line."""
    along = segments.p1 - segments.p0
    unit = along / np.maximum(np.hypot(along[:, 0], along[:, 1]), 1e-12)[:, None]
    half = 0.5 * SEGMENT_M * unit
    centre = segments.centre
    return WallSegments(centre - half, centre + half, segments.normal)


class LiftRecorder:
    """Stands in for MissionCore.wall_gains: answers as it does, and records for each call
    (one per refining decision ranked by pixels) the pool's best lift both ways."""

    def __init__(self, core):
        self.core = core
        self.answer = core.wall_gains
        self.best: list[tuple[int, int] | None] = []

    def __call__(self, candidates_xy):
        gains = self.answer(candidates_xy)
        if gains is None:
            self.best.append(None)
            return None
        walls = self.core._poor_walls[1]  # the poor walls the answer was counted on
        pieces = decimetre_pieces(walls.segments)
        captures = [(c.x, c.y) for c in self.core.captures]
        poor = segment_pixels(walls.occupied, walls.geometry, pieces, captures) < 20.0
        kept = WallSegments(pieces.p0[poor], pieces.p1[poor], pieces.normal[poor])
        stretched = segments_reaching(walls.occupied, walls.geometry, kept, candidates_xy)
        self.best.append((int(gains.max(initial=0)), int(stretched.max(initial=0))))
        return gains


def recorded_run(job: tuple[str, int]) -> dict:
    """One world and seed with the default angle planner: its curves and, per decision,
    None or (for a refining decision ranked by pixels) the pool's best lifts."""
    text, seed = job
    world = world_of(text)
    starts = seeded_starts(world, 1, seed)
    sim = SimOptions(planner="angle", robots=1, starts=starts, seed=seed, panorama_width=None)
    mission = SimulatedMission(world, sim)
    recorder = LiftRecorder(mission.core)
    mission.core.wall_gains = recorder
    result = mission.run()
    # One robot asks for wall gains once per refining decision, and for nothing else.
    best = iter(recorder.best)
    lifts = [next(best) if d.phase == "refine" else None for d in result.decisions]
    if next(best, "none left") != "none left":
        raise RuntimeError(f"{world.name}: more wall-gain calls than refining decisions")
    curves = curve_fields(world, captures_document(result), result.sim_seconds)
    return {"world": world.name, "seed": seed, "panoramas": len(result.captures),
            "lifts": lifts, "seen": curves["curve_seen"]}  # fmt: skip


def cut(run: dict, kind: int, bar: int) -> int:
    """The captures the run keeps when refining stops below the bar: one at the start, one
    per goal before the first refining decision whose best lift is under it."""
    for i, lift in enumerate(run["lifts"]):
        if lift is not None and lift[kind] < bar:
            return i + 1
    return run["panoramas"]


def reference(bench: list[Path], world: str, planner: str) -> list[dict]:
    for folder in bench:
        runs = sorted(folder.glob(f"runs/{world}-1r/{planner}/seed*/summary.json"))
        if runs:
            return [json.loads(p.read_text()) for p in runs]
    return []


def targets(runs: list[dict], kept: list[int], frontier: list[dict], occupancy: list[dict]):
    """(mean panoramas, mean seen share, whether each of TARGETS is met)."""
    panoramas = float(np.mean(kept))
    seen = float(np.mean([r["seen"][k] for r, k in zip(runs, kept, strict=True)]))
    f_panoramas = np.mean([r["panoramas"] for r in frontier])
    f_seen = np.mean([r["share_seen_under_threshold"] for r in frontier])
    o_seen = np.mean([r["share_seen_under_threshold"] for r in occupancy])
    return panoramas, seen, (panoramas <= 2 * f_panoramas, seen <= 0.7 * f_seen, seen < o_seen)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", type=Path, nargs="+", required=True,
                        help="vantage benchmark --out folders with the worlds' runs")  # fmt: skip
    parser.add_argument("--worlds", nargs="+", required=True, help="one-robot worlds")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--bars", type=int, nargs="+", default=[1, 2, 3, 4])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    names = {text: world_of(text).name for text in args.worlds}
    refs = {}
    for name in names.values():
        refs[name] = [reference(args.bench, name, p) for p in ("frontier", "occupancy")]
        if not all(refs[name]):
            parser.error(f"no --bench folder has one-robot frontier and occupancy runs of {name}")
    jobs = [(text, seed) for text in args.worlds for seed in range(args.seeds)]
    # Spawned, not forked: loading the worlds above started numba's OpenMP threads here.
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=spawn) as pool:
        runs = list(pool.map(recorded_run, jobs))
    by_world = {name: [r for r in runs if r["world"] == name] for name in names.values()}
    default = {w: targets(rs, [r["panoramas"] for r in rs], *refs[w]) for w, rs in by_world.items()}
    print(json.dumps({"lift": "none (the default)", "bar": None,
                      **_counts(default)}), flush=True)  # fmt: skip
    for kind, lift in enumerate(LIFTS):
        for bar in args.bars:
            scored = {}
            for w, rs in by_world.items():
                scored[w] = targets(rs, [cut(r, kind, bar) for r in rs], *refs[w])
                if scored[w][2] != default[w][2]:
                    print(json.dumps(_world_line(w, lift, bar, scored[w], default[w])))
            print(json.dumps({"lift": lift, "bar": bar, **_counts(scored)}), flush=True)


def _counts(scored: dict) -> dict:
    """The targets met over all worlds, the worlds over the panorama bound, and the means."""
    met = {t: int(sum(s[2][i] for s in scored.values())) for i, t in enumerate(TARGETS)}
    return {
        "worlds": len(scored), **met,
        "over_the_panorama_bound": [w for w, s in scored.items() if not s[2][0]],
        "mean_panoramas": round(float(np.mean([s[0] for s in scored.values()])), 2),
        "mean_seen_pct": round(100 * float(np.mean([s[1] for s in scored.values()])), 2),
    }  # fmt: skip


def _world_line(world: str, lift: str, bar: int, scored, default) -> dict:
    return {
        "world": world, "lift": lift, "bar": bar,
        "panoramas": round(scored[0], 1), "default_panoramas": round(default[0], 1),
        "seen_pct": round(100 * scored[1], 2), "default_seen_pct": round(100 * default[1], 2),
        "met": [t for t, ok in zip(TARGETS, scored[2], strict=True) if ok],
        "default_met": [t for t, ok in zip(TARGETS, default[2], strict=True) if ok],
    }  # fmt: skip


if __name__ == "__main__":
    main()
