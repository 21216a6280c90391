"""07: where issue 11's mission time goes, seed by seed, in finished benchmark folders.

The time target asks the angle planner to reach frontier's final share (all wall segments
unseen or under 20 px) within frontier's own mission time. This script reads each
one-robot world of the given `vantage benchmark` folders and, for every seed that has an
angle and a frontier run, splits the angle run's time to that share into its panoramas
(36 s each) and its drive, against the frontier run's:

    vantage benchmark --seeds 3 --out out/full
    python examples/07_time_to_reach.py --bench out/full [more folders] [--phases]

It prints one JSON line per seed, then one line for all of them: the seeds that meet the
target, and the medians and quartiles of

- "panoramas": the angle run's panoramas up to the share, over the frontier run's;
- "drive": the angle run's drive up to the share, over the frontier run's whole drive;
- "frontier_drive_share": the frontier run's drive over its mission time.

With --phases it also runs each angle mission again (as `vantage benchmark` ran it: the
folder's starts, seed and planner options) for its decisions, and says whether the share
was reached while the run was still exploring: before its first refining panorama. It
also gives, at that panorama, the run's unseen and poorly imaged (seen, under 20 px)
shares of all segments less the frontier run's at its end, and the run's drive (seconds
between panoramas, less their capture) while exploring and while refining, against the
frontier run's. The summary line then counts the seeds met in each group, with the means
of those, and gives the seconds of drive per hop in each phase and in frontier's runs, all
seeds pooled. Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from server.evaluation.curves import reached_at
from server.evaluation.runs import one_robot_pairs, run_again
from server.explore.decision import PlannerOptions

CAPTURE_S = PlannerOptions().capture_s


def seed_pairs(folder: Path) -> list[tuple[dict, dict]]:
    """(angle summary, frontier summary) of every seed of every one-robot world."""
    return [(angle, frontier) for _, angle, frontier in one_robot_pairs(folder)]


def seed_line(angle: dict, frontier: dict) -> dict:
    """The time target of one seed, split into panoramas and drive."""
    share = frontier["curve_all"][-1]
    frontier_s = frontier["curve_end_s"]
    frontier_drive_s = frontier_s - CAPTURE_S * frontier["panoramas"]
    reached_s = reached_at(angle, share)
    line = {
        "world": angle["world"],
        "seed": angle["seed"],
        "frontier_share": share,
        "frontier_s": frontier_s,
        "reaches_s": reached_s,
        "met": reached_s is not None and reached_s <= frontier_s,
        "frontier_drive_share": round(frontier_drive_s / frontier_s, 4),
        "panoramas_to_share": None,
        "panoramas": None,
        "drive": None,
    }
    if reached_s is None:
        return line
    k = next(k for k, v in enumerate(angle["curve_all"]) if v <= share)
    line["panoramas_to_share"] = k
    line["panoramas"] = round(k / frontier["panoramas"], 4)
    if frontier_drive_s > 0:
        line["drive"] = round((reached_s - CAPTURE_S * k) / frontier_drive_s, 4)
    return line


def unseen_and_poor(summary: dict, k: int) -> tuple[float, float]:
    """(unseen, seen but under 20 px) as shares of all wall segments after k panoramas, from
    the curves: "all" is their sum, "seen" the second over the seen segments."""
    everything, seen = summary["curve_all"][k], summary["curve_seen"][k]
    if seen is None or seen >= 1.0:
        return everything, 0.0
    unseen = (everything - seen) / (1.0 - seen)
    return unseen, everything - unseen


def hop_drives(summary: dict) -> list[float]:
    """Seconds of drive before each panorama after the start's, from the capture times."""
    t = summary["curve_t"]
    return [t[i] - t[i - 1] - CAPTURE_S for i in range(1, len(t))]


def exploration_end(line: dict, angle: dict, frontier: dict, first: int | None) -> None:
    """The phase fields of a seed's line, given the angle run's first refining panorama."""
    reached = line["panoramas_to_share"]
    explored = angle["panoramas"] if first is None else first
    drives, frontier_drives = hop_drives(angle), hop_drives(frontier)
    line["exploring_hops"] = explored - 1
    line["exploring_drive_s"] = round(sum(drives[: explored - 1]), 3)
    line["refining_hops"] = len(drives) - (explored - 1)
    line["refining_drive_s"] = round(sum(drives[explored - 1 :]), 3)
    line["frontier_hops"] = len(frontier_drives)
    line["frontier_hop_drive_s"] = round(sum(frontier_drives), 3)
    line["first_refining_panorama"] = first
    line["while_exploring"] = reached is not None and reached <= explored
    line["exploring_panoramas"] = explored
    line["frontier_panoramas"] = frontier["panoramas"]
    unseen, poor = unseen_and_poor(angle, explored)
    frontier_unseen, frontier_poor = unseen_and_poor(frontier, frontier["panoramas"])
    line["unseen_over_frontier_pp"] = round(100 * (unseen - frontier_unseen), 2)
    line["poor_over_frontier_pp"] = round(100 * (poor - frontier_poor), 2)


def first_refining_panorama(angle: dict) -> int | None:
    """How many panoramas the angle run had taken when it first went to refine (None: it
    never did), from its decisions when run again as the benchmark ran it."""
    result = run_again(angle)
    goals = [d for d in result.decisions if d.goal_xy is not None]
    # The start's panorama comes first; panorama i + 1 follows the i-th goal.
    return next((i + 1 for i, d in enumerate(goals) if d.phase == "refine"), None)


def quartiles(values: list[float]) -> dict | None:
    if not values:
        return None
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    return {"median": round(float(median), 2), "q1": round(float(q1), 2), "q3": round(float(q3), 2)}


def summary_line(lines: list[dict]) -> dict:
    summary = {
        "seeds": len(lines),
        "met": sum(line["met"] for line in lines),
        "never_reached": sum(line["reaches_s"] is None for line in lines),
        **{
            key: quartiles([line[key] for line in lines if line[key] is not None])
            for key in ("panoramas", "drive", "frontier_drive_share")
        },
    }
    if lines and "while_exploring" in lines[0]:
        for group, exploring in (("while_exploring", True), ("after_exploring", False)):
            chosen = [line for line in lines if line["while_exploring"] is exploring]
            summary[group] = {
                "seeds": len(chosen),
                "met": sum(line["met"] for line in chosen),
                **{
                    f"mean_{key}": round(float(np.mean([line[key] for line in chosen])), 2)
                    for key in (
                        "exploring_panoramas", "frontier_panoramas",
                        "unseen_over_frontier_pp", "poor_over_frontier_pp",
                    )
                    if chosen
                },
            }  # fmt: skip
        total = {
            key: sum(line[key] for line in lines)
            for key in (
                "exploring_hops", "exploring_drive_s", "refining_hops", "refining_drive_s",
                "frontier_hops", "frontier_hop_drive_s",
            )
        }  # fmt: skip
        summary["drive_per_hop_s"] = {
            phase: round(total[drive] / total[hops], 2) if total[hops] else None
            for phase, hops, drive in (
                ("exploring", "exploring_hops", "exploring_drive_s"),
                ("refining", "refining_hops", "refining_drive_s"),
                ("frontier", "frontier_hops", "frontier_hop_drive_s"),
            )
        }
        if total["frontier_hop_drive_s"] > 0:
            summary["exploring_drive_over_frontier"] = round(
                total["exploring_drive_s"] / total["frontier_hop_drive_s"], 3
            )
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", type=Path, nargs="+", required=True, help="benchmark folders")
    parser.add_argument("--phases", action="store_true", help="run each angle mission again")
    parser.add_argument("--jobs", type=int, default=2, help="processes for --phases")
    args = parser.parse_args(argv)
    pairs = []
    for folder in args.bench:
        found = seed_pairs(folder)
        if not found:
            parser.exit(2, f"error: {folder} has no one-robot angle and frontier runs\n")
        pairs += found
    lines = [seed_line(angle, frontier) for angle, frontier in pairs]
    if args.phases:
        with ProcessPoolExecutor(args.jobs) as pool:
            firsts = list(pool.map(first_refining_panorama, [angle for angle, _ in pairs]))
        for line, (angle, frontier), first in zip(lines, pairs, firsts, strict=True):
            exploration_end(line, angle, frontier, first)
    for line in lines:
        print(json.dumps(line))
    print(json.dumps(summary_line(lines)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
