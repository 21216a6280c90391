"""examples/04_refine_oracle.py: its ground-truth wall gains against scoring every view from
scratch, and the script end to end on a real benchmark folder."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from server.evaluation.metric import segment_pixels, wall_segments
from server.evaluation.runs import seeded_starts, world_of
from server.evaluation.visibility import reachable_from_any

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "04_refine_oracle.py"


@pytest.fixture(scope="module")
def oracle(example):
    return example(SCRIPT.name)


def _points_in(mask: np.ndarray, world, count: int, seed: int) -> np.ndarray:
    """count random cell centres of mask, in metres."""
    rows, cols = np.nonzero(mask)
    pick = np.random.default_rng(seed).choice(len(rows), count, replace=False)
    x, y = world.geometry.world_from_cell(rows[pick], cols[pick])
    return np.stack([x, y], axis=1)


def test_truth_gains_count_what_each_view_would_lift_as_scoring_from_scratch_does(oracle):
    """Gains, asked again as captures arrive (the oracle keeps its best pixels between calls),
    equal the slow reading: each candidate alone, scored with segment_pixels, counted where
    it reaches 20 px on a segment that every capture so far leaves under 20 px (or unseen)."""
    world = world_of("hallway")
    starts = seeded_starts(world, 1, 0)
    reachable = reachable_from_any(world.solid, world.geometry, starts)
    segments = wall_segments(world.solid, world.geometry, reachable)
    points = _points_in(reachable, world, 24, seed=1)
    captures: list = []
    gains = oracle.TruthGains(world, starts, lambda: captures)
    candidates, taken = points[:12], points[12:]
    for step in range(4):
        got = gains(candidates)
        best = segment_pixels(world.solid, world.geometry, segments, np.array(captures))
        poor = best < 20.0
        want = [
            int(np.count_nonzero(poor & (segment_pixels(
                world.solid, world.geometry, segments, [c]
            ) >= 20.0)))
            for c in candidates
        ]  # fmt: skip
        assert got.tolist() == want
        captures.extend(taken[3 * step : 3 * step + 3].tolist())
    before_any_capture = oracle.TruthGains(world, starts, lambda: [])(candidates)
    assert sum(want) < sum(before_any_capture)  # the captures lifted some of the walls


def test_the_script_reads_a_benchmark_folder_and_prints_both_lines(quick_benchmark):
    """A --quick benchmark (hallway, one seed, at most 24 panoramas) as the folder; the
    oracle's run is a full mission, so it reaches frontier's share in its own time."""
    bench = quick_benchmark
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(bench), "--worlds", "hallway", "--seeds", "1"],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert [line["angle"] for line in lines] == ["benchmark", "oracle"]
    benchmark, truth = lines
    assert benchmark["world"] == truth["world"] == "hallway"
    assert benchmark["frontier_s"] == truth["frontier_s"] > 0
    assert benchmark["panoramas"] <= 24 < truth["panoramas"]
    assert 0 < truth["mean_all_by_time"] < 100


def test_the_script_names_a_folder_without_the_world(tmp_path):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(tmp_path), "--worlds", "hallway"],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2
    assert "has no one-robot angle and frontier runs of hallway" in out.stderr
    assert "Traceback" not in out.stderr
