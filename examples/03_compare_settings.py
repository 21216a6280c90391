"""03: judge planner settings by the issue-11 targets, against frontier and occupancy CSQMI.

Per world, runs frontier and occupancy CSQMI with their defaults (the references), then the
angle planner once per variant, all from the benchmark's starts for --seed (seed 0: the
world's default starts; seed k: each start moved by up to 0.5 m, as `vantage benchmark`).
One JSON line per variant:

- `panoramas`, `mission_min`: its finish; `frontier_panoramas`, `frontier_min`: frontier's;
- `worst_gap_pp` at `gap_at` panoramas: the largest amount its "all" curve (segments unseen
  or under 20 px) lies above the better of the two references at any budget from 1
  panorama to its finish (a finished reference keeps its final share);
- `all`, `seen`: its final shares (%); `frontier_seen`, `occupancy_seen`: the references';
- `reaches_frontier_min`: the mission time at which its "all" share first reaches
  frontier's final share (null: never);
- `at_frontier_fractions`: its "all" share at 25/50/75/100 % of frontier's panoramas,
  `frontier_at_fractions` frontier's own;
- `seen_at_16`: its seen share after 16 panoramas (the hallway target).

    python examples/03_compare_settings.py --world hallway --world small_house \\
        --variant spacing-1.5:capture_spacing_m=1.5 --variant refine-75:refine_reward=75
    python examples/03_compare_settings.py --world office --robots 5 \\
        --variant independent:beam_subset=independent
    python examples/03_compare_settings.py --world hallway --seed 1 \\
        --variant margin-2:refine_margin=2 --variant tour-3:tour_stops=3

`--variant NAME:OPTION=VALUE,OPTION=VALUE` sets planner options (server/explore/decision.py,
PlannerOptions) for the angle planner only; the variant "default" (no options) is always
run first. A world is a built-in name or a YAML (e.g. one written by `vantage worlds
generate`). Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from server.evaluation.metric import quality_curve, wall_segments
from server.evaluation.runs import seeded_starts
from server.evaluation.visibility import reachable_from_any
from server.explore.registry import planner_spec
from server.missions.parameters import parse_option
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds.world import load_world

REFERENCES = ("frontier", "occupancy")
FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def parse_variant(text: str) -> tuple[str, dict]:
    name, _, settings = text.partition(":")
    if not name:
        raise argparse.ArgumentTypeError(f"variant {text!r} needs a name: NAME:OPTION=VALUE")
    try:
        return name, dict(parse_option(item) for item in settings.split(",") if item)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"variant {name}: {exc}") from None


def run(world, planner: str, robots: int, seed: int, settings: dict) -> dict:
    """One headless mission; its "all" and "seen" curves and capture times."""
    starts = seeded_starts(world, robots, seed)
    options = SimOptions(
        planner=planner,
        robots=robots,
        starts=tuple(starts),
        planner_options=planner_spec(planner).options(**settings),
    )
    started = time.perf_counter()
    result = SimulatedMission(world, options).run()
    reachable = reachable_from_any(world.solid, world.geometry, result.starts)
    segments = wall_segments(world.solid, world.geometry, reachable)
    captures = sorted(result.captures, key=lambda c: c.t)
    curve = quality_curve(world.solid, world.geometry, segments, [(c.x, c.y) for c in captures])
    return {
        "all": np.asarray(curve["all"]),
        "seen": np.asarray(curve["seen"]),
        "t": np.array([c.t for c in captures]),
        "end_s": result.sim_seconds,
        "wall_s": time.perf_counter() - started,
    }


def _at(curve: np.ndarray, k: int) -> float:
    """A curve's share after k panoramas; a finished run keeps its final share."""
    return float(curve[min(k, len(curve) - 1)])


def _pct(value: float) -> float | None:
    return None if np.isnan(value) else round(100 * value, 1)


def judge(name: str, run_: dict, refs: dict) -> dict:
    frontier = refs["frontier"]
    n, n_frontier = len(run_["all"]) - 1, len(frontier["all"]) - 1
    best_other = np.array([min(_at(r["all"], k) for r in refs.values()) for k in range(n + 1)])
    gaps = run_["all"] - best_other
    k = int(np.argmax(gaps[1:])) + 1 if n else 0
    reached = np.flatnonzero(run_["all"][1:] <= frontier["all"][-1])
    budgets = [max(1, round(f * n_frontier)) for f in FRACTIONS]
    return {
        "variant": name,
        "panoramas": n,
        "mission_min": round(run_["end_s"] / 60, 1),
        "frontier_panoramas": n_frontier,
        "frontier_min": round(frontier["end_s"] / 60, 1),
        "worst_gap_pp": round(100 * float(gaps[k]), 2),
        "gap_at": k,
        "all": _pct(run_["all"][-1]),
        "seen": _pct(run_["seen"][-1]),
        "frontier_seen": _pct(frontier["seen"][-1]),
        "occupancy_seen": _pct(refs["occupancy"]["seen"][-1]),
        "reaches_frontier_min": round(run_["t"][reached[0]] / 60, 1) if len(reached) else None,
        "at_frontier_fractions": [_pct(_at(run_["all"], b)) for b in budgets],
        "frontier_at_fractions": [_pct(_at(frontier["all"], b)) for b in budgets],
        "seen_at_16": _pct(_at(run_["seen"], 16)),
        "wall_s": round(run_["wall_s"], 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", action="append", required=True)
    parser.add_argument(
        "--robots", type=int, action="append", help="one per --world (default 1 each)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--variant", type=parse_variant, action="append", default=[])
    args = parser.parse_args()
    robots = args.robots or [1] * len(args.world)
    if len(robots) != len(args.world):
        parser.error(f"{len(args.world)} worlds but {len(robots)} --robots")
    for world_name, team in zip(args.world, robots, strict=True):
        world = load_world(world_name)
        refs = {p: run(world, p, team, args.seed, {}) for p in REFERENCES}
        for name, settings in [("default", {}), *args.variant]:
            line = judge(name, run(world, "angle", team, args.seed, settings), refs)
            print(json.dumps({"world": world.name, "robots": team, "seed": args.seed} | line))


if __name__ == "__main__":
    main()
