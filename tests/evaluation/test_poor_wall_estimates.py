"""examples/12_poor_wall_estimates.py: the live map's estimates at a run's end, on a real
`vantage benchmark --quick` folder (the hallway, at most 24 panoramas)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from server.evaluation.runs import run_again, stored_summaries
from server.missions.quality_map import poorly_imaged_shares

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "12_poor_wall_estimates.py"


@pytest.fixture(scope="module")
def script(example):
    return example(SCRIPT.name)


def test_the_count_is_the_live_maps_share_and_the_truth_is_the_runs(script, quick_benchmark):
    """The run taken again (server.evaluation.runs.run_again) ends where the folder's did;
    its "count" is what the mission core's planner reads (quality_map.poorly_imaged_shares),
    and so is "long" with the full segments' length; "true" is the run's own metric."""
    (summary,) = stored_summaries(quick_benchmark, ("angle",))
    result = run_again(summary)  # raises unless it takes the folder's panoramas
    grid, captures = result.team_grid, [(c.x, c.y) for c in result.captures]
    line = script.estimates(summary)
    assert line["true"] == summary["share_seen_under_threshold"]
    count, long = poorly_imaged_shares(grid, captures)  # all, and the full segments
    assert line["count"] == round(count, 4)
    assert line["long"] == (None if long is None else round(long, 4))
    for key in ("count", "length", "long", "fragments"):
        assert 0.0 <= line[key] <= 1.0
    assert line["fragments"] > 0.0  # a run's ends and steps are shorter than 10 cm


def test_the_script_prints_a_line_a_run_and_names_an_empty_choice(quick_benchmark):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(quick_benchmark)],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    (line,) = [json.loads(text) for text in out.stdout.splitlines()]
    assert line["world"] == "hallway" and line["seed"] == 0
    none = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(quick_benchmark), "--worlds", "willow"],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert none.returncode != 0 and "holds no angle run of those worlds" in none.stderr
