"""08: a setting's angle runs read beside another folder's baselines.

`vantage benchmark --set X` applies X to occupancy CSQMI too, since it is the same planner
on one layer. A setting that slows the default's early budgets then slows that baseline
as well, and the report's every-budget gap does not see it. This script reads the angle
and augmented-frontier runs of one folder beside the occupancy CSQMI and frontier runs of
another, and prints issue 11's every-budget and mission-time targets as the report reads
them (`server.evaluation.curves.quality_curves`):

    vantage benchmark --worlds out/gen3/*.yaml --seeds 3 --set X --out out/variant
    python examples/08_read_beside.py --angle out/variant --baselines out/default

It prints one JSON line per world both folders hold, then one line for all of them. Read
both ways round (each folder's angle runs beside the other's baselines): a default whose
exploration is its one-layer baseline's has no gap against that baseline until it
refines, so a change to the exploring rule shows gaps in both directions. Nothing is
written to disk.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from server.evaluation.curves import quality_curves
from server.evaluation.runs import stored_summaries

FROM_ANGLE = ("angle", "augmented-frontier")
"""Planners read from --angle (augmented frontier is matched to the angle run's count)."""
FROM_BASELINES = ("occupancy", "frontier")


def read_beside(angle: Path, baselines: Path) -> list[dict]:
    """One line per world that both folders hold: the every-budget gap and the time target."""
    mine, theirs = stored_summaries(angle, FROM_ANGLE), stored_summaries(baselines, FROM_BASELINES)
    both = {_world(s) for s in mine} & {_world(s) for s in theirs}
    lines = []
    for doc in quality_curves([s for s in mine + theirs if _world(s) in both]):
        gap, time = doc["gap_target"], doc["curve_targets"][0]
        lines.append(
            {
                "world": doc["world"],
                "robots": doc["robots"],
                "gap_pp": None if gap is None else gap["pp"],
                "gap_met": None if gap is None else gap["met"],
                "time_met": time["met"],
                "seeds_met": time["seeds_met"],
                "seeds_compared": time["seeds_compared"],
            }
        )
    return sorted(lines, key=_world)


def _world(run: dict) -> tuple[str, int]:
    return run["world"], run["robots"]


def summary_line(lines: list[dict]) -> dict:
    gaps = [line for line in lines if line["gap_met"] is not None]
    return {
        "plans": len(lines),
        "gap_met": sum(line["gap_met"] for line in gaps),
        "gap_missed": [(line["world"], line["gap_pp"]) for line in gaps if not line["gap_met"]],
        "time_met": sum(line["time_met"] for line in lines),
        "seeds_met": sum(line["seeds_met"] for line in lines),
        "seeds_compared": sum(line["seeds_compared"] for line in lines),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--angle", type=Path, required=True, help="folder of the angle runs")
    parser.add_argument("--baselines", type=Path, required=True, help="folder of the baselines")
    args = parser.parse_args(argv)
    lines = read_beside(args.angle, args.baselines)
    if not lines:
        parser.exit(
            2,
            f"error: no world has angle runs in {args.angle} and occupancy or frontier "
            f"runs in {args.baselines}\n",
        )
    for line in lines:
        print(json.dumps(line))
    print(json.dumps(summary_line(lines)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
