"""02: try planner settings on a world and read their quality curves.

Runs one headless mission per setting (exact scans, no images) and prints, per run, its
panoramas, mission time, final blind-spot shares and the curve at a few budgets: the share
of 10 cm wall segments unseen or under 20 px after the first k panoramas. One JSON line per
run, so a sweep can be kept and compared.

    python examples/02_planner_settings.py --world hallway --planner angle
    python examples/02_planner_settings.py --world office --robots 5 --planner angle \\
        --set refine_reward=100 --set explore_first=false
    python examples/02_planner_settings.py --world small_house --planner paper

`--set NAME=VALUE` overrides one of the planner's options (server/explore/decision.py,
PlannerOptions); the rest are the planner's defaults (server/explore/registry.py).
"""

from __future__ import annotations

import argparse
import json
import time

from server.evaluation.metric import quality_curve, wall_segments
from server.evaluation.visibility import reachable_from_any
from server.explore.registry import PLANNER_NAMES, planner_spec
from server.missions.parameters import parse_option
from server.missions.simulation import SimOptions, SimulatedMission
from server.worlds.world import load_world

BUDGETS = (5, 10, 15, 20, 30, 50, 100, 200)


def parse_setting(text: str) -> tuple[str, object]:
    """One --set NAME=VALUE, typed as PlannerOptions declares it."""
    try:
        return parse_option(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def run(world_name: str, planner: str, robots: int, settings: dict) -> dict:
    world = load_world(world_name)
    options = SimOptions(
        planner=planner, robots=robots, planner_options=planner_spec(planner).options(**settings)
    )
    started = time.perf_counter()
    result = SimulatedMission(world, options).run()
    reachable = reachable_from_any(world.solid, world.geometry, result.starts)
    segments = wall_segments(world.solid, world.geometry, reachable)
    captures = sorted(result.captures, key=lambda c: c.t)
    curve = quality_curve(world.solid, world.geometry, segments, [(c.x, c.y) for c in captures])
    shares = curve["all"]
    n = len(captures)
    return {
        "world": world_name,
        "planner": planner,
        "robots": robots,
        "settings": settings,
        "panoramas": n,
        "mission_min": round(result.sim_seconds / 60, 1),
        "final_all": round(float(shares[-1]), 4),
        "final_seen": round(float(curve["seen"][-1]), 4),
        "mean_all": round(float(shares[1:].mean()), 4) if n else None,
        "at": {k: round(float(shares[min(k, n)]), 4) for k in BUDGETS},
        "termination": result.termination,
        "wall_s": round(time.perf_counter() - started, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="hallway")
    drivable = [n for n in PLANNER_NAMES if planner_spec(n).live]  # augmented needs a drive
    parser.add_argument("--planner", default="angle", choices=drivable)
    parser.add_argument("--robots", type=int, default=1)
    parser.add_argument("--set", type=parse_setting, action="append", default=[])
    args = parser.parse_args()
    print(json.dumps(run(args.world, args.planner, args.robots, dict(args.set))))


if __name__ == "__main__":
    main()
