"""12: the live quality map's estimate of poorly imaged known wall at a run's end, against
the truth, in finished benchmark folders.

The lower refine bar (`refine_poor_reward`) applies while the live quality map
(`server/missions/quality_map.py`) reads at least `refine_poor_share` of the known wall
seen under 20 px. docs/results.md finds that estimate low on willow and high on the open
halls. This script runs each angle mission of the given folders again, as `vantage
benchmark` ran it (the folder's starts, seed, team and planner options), and reads the
team's final map three ways beside the run's true share of seen segments under 20 px:

- "count": the live map's own share, a count of its 10 cm segments (the rule's input);
- "length": the same weighted by each segment's length, so that a 5 cm end of a run or a
  slanted wall's one-cell step counts for half a segment or less;
- "long": only the segments at least quality_map.FULL_SEGMENT_M long (full 10 cm ones).

    vantage benchmark --seeds 3 --out out/full
    python examples/12_poor_wall_estimates.py --bench out/full --worlds willow hall-3 --seeds 0

It prints one JSON line per run. Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from server.evaluation.metric import DEFAULT_THRESHOLD_PX, PAPER_WIDTH_PX
from server.evaluation.runs import run_again, stored_summaries
from server.missions.quality_map import FULL_SEGMENT_M, _known_wall_pixels


def read_map(grid, captures: np.ndarray) -> dict:
    """The three estimates of the known wall seen under 20 px, and the fragments' share of
    the known wall segments."""
    segments, pixels = _known_wall_pixels(grid, grid.collapsed(), captures, PAPER_WIDTH_PX)
    seen, length = pixels > 0, segments.length_m
    poor, long = seen & (pixels < DEFAULT_THRESHOLD_PX), length >= FULL_SEGMENT_M

    def share(mask: np.ndarray, weight: np.ndarray) -> float | None:
        total = weight[seen & mask].sum()
        return round(float(weight[poor & mask].sum() / total), 4) if total else None

    every, ones = np.ones(len(segments), dtype=bool), np.ones(len(segments))
    return {
        "count": share(every, ones),
        "length": share(every, length),
        "long": share(long, ones),
        "fragments": round(float((~long).mean()), 3) if len(segments) else None,
    }


def estimates(summary: dict) -> dict:
    """The run's true seen share under 20 px beside the estimates from its final map (the
    mission taken again as the benchmark took it)."""
    try:
        result = run_again(summary)
    except RuntimeError as exc:
        raise SystemExit(str(exc)) from None
    captures = np.array([[c.x, c.y] for c in result.captures])
    grid = result.team_grid
    return {
        "world": summary["world"],
        "robots": summary["robots"],
        "seed": summary["seed"],
        "panoramas": summary["panoramas"],
        "true": summary["share_seen_under_threshold"],
        **read_map(grid, captures),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bench", type=Path, nargs="+", required=True)
    parser.add_argument("--worlds", nargs="+", help="only these worlds (default: all)")
    parser.add_argument("--seeds", type=int, nargs="+", help="only these seeds (default: all)")
    args = parser.parse_args(argv)
    for folder in args.bench:
        try:
            runs = stored_summaries(folder, ("angle",))
        except (OSError, ValueError) as exc:
            raise SystemExit(f"cannot read {folder}: {exc}") from None
        runs = [
            s
            for s in runs
            if (not args.worlds or s["world"] in args.worlds)
            and (not args.seeds or s["seed"] in args.seeds)
        ]
        if not runs:
            raise SystemExit(f"{folder} holds no angle run of those worlds and seeds")
        for summary in runs:
            print(json.dumps(estimates(summary)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
