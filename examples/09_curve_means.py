"""09: how far a setting moves a planner's quality curves, plan by plan, between two
finished benchmark folders.

The rounds in docs/results.md give a setting's "curves" column: the mean share of wall
segments unseen or under 20 px over the whole curve, by panoramas and by mission time,
less the default's. This script computes it from two folders:

    python examples/09_curve_means.py --bench out/variant --against out/default [--planner P]

For each world both folders hold, each run's mean share is taken over panoramas 1 to H
and over mission time 0 to T, where H and T are the largest finish and the longest run of
that planner in either folder (a run that has finished keeps its final share). The means
over seeds are compared. It prints one JSON line per world, then one for all of them: the
mean difference in percentage points and the plans on which the setting is lower.
Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from server.evaluation.aggregate import group_runs
from server.evaluation.curves import curve_to, finish, time_mean_to
from server.evaluation.runs import stored_summaries


def by_world(folder: Path, planner: str) -> dict[tuple[str, int], list[dict]]:
    """{(world, robots): the planner's finished runs in the folder}."""
    return {
        key: runs[planner] for key, runs in group_runs(stored_summaries(folder, (planner,))).items()
    }


def compare(variant: Path, default: Path, planner: str) -> list[dict]:
    mine, theirs = by_world(variant, planner), by_world(default, planner)
    lines = []
    for key in sorted(set(mine) & set(theirs)):
        both = mine[key] + theirs[key]
        horizon = max(map(finish, both))
        horizon_s = max(s["curve_end_s"] for s in both)
        line = {
            "world": key[0],
            "robots": key[1],
            "horizon_panoramas": horizon,
            "horizon_s": horizon_s,
        }
        for name, runs in (("variant", mine[key]), ("default", theirs[key])):
            by_panoramas = [curve_to(s, horizon)[1:].mean() for s in runs]
            line[f"{name}_panoramas_pp"] = round(100 * float(np.mean(by_panoramas)), 3)
            by_time = [time_mean_to(s, horizon_s) for s in runs]
            line[f"{name}_time_pp"] = round(100 * float(np.mean(by_time)), 3)
        lines.append(line)
    return lines


def summary_line(lines: list[dict]) -> dict:
    by_panoramas = [line["variant_panoramas_pp"] - line["default_panoramas_pp"] for line in lines]
    by_time = [line["variant_time_pp"] - line["default_time_pp"] for line in lines]
    return {
        "plans": len(lines),
        "panoramas_pp": round(float(np.mean(by_panoramas)), 2),
        "lower_by_panoramas": sum(d < 0 for d in by_panoramas),
        "time_pp": round(float(np.mean(by_time)), 2),
        "lower_by_time": sum(d < 0 for d in by_time),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", type=Path, required=True, help="the setting's folder")
    parser.add_argument("--against", type=Path, required=True, help="the default's folder")
    parser.add_argument("--planner", default="angle", help="whose curves (default: angle)")
    args = parser.parse_args(argv)
    lines = compare(args.bench, args.against, args.planner)
    if not lines:
        parser.exit(
            2, f"error: no world has {args.planner} runs in both {args.bench} and {args.against}\n"
        )
    for line in lines:
        print(json.dumps(line))
    print(json.dumps(summary_line(lines)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
