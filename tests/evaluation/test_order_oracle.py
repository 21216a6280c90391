"""examples/11_order_oracle.py: the shortest order of a run's views, against trying every
order, and the script on a real `vantage benchmark --quick` folder."""

import json
import subprocess
import sys
from itertools import permutations
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "11_order_oracle.py"


@pytest.fixture(scope="module")
def oracle(example):
    return example(SCRIPT.name)


def distances(points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    return np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))


def brute_force_order(oracle, dist: np.ndarray) -> tuple[int, ...]:
    """The shortest open path from view 0 through all the others, by trying every order."""
    orders = permutations(range(1, len(dist)))
    return min(orders, key=lambda order: oracle.path_length(order, dist))


def test_views_on_a_line_are_taken_end_to_end(oracle):
    """0 at x = 0, then views at x = 3, 1, 2 (ids 1, 2, 3): the best order is 2, 3, 1."""
    dist = distances([(0, 0), (3, 0), (1, 0), (2, 0)])
    assert oracle.held_karp_order(dist) == (2, 3, 1)
    assert oracle.path_length((2, 3, 1), dist) == 3.0
    assert oracle.path_length((1, 2, 3), dist) == 3.0 + 2.0 + 1.0
    assert oracle.held_karp_order(distances([(0, 0)])) == ()
    assert oracle.held_karp_order(distances([(0, 0), (5, 5)])) == (1,)


@pytest.mark.parametrize("views", [2, 3, 5, 7])
def test_held_karp_is_as_short_as_every_order_tried(oracle, views):
    rng = np.random.default_rng(views)
    for _ in range(5):
        dist = distances(rng.uniform(0, 20, (views + 1, 2)))
        exact = oracle.held_karp_order(dist)
        assert sorted(exact) == list(range(1, views + 1))
        best = brute_force_order(oracle, dist)
        assert oracle.path_length(exact, dist) == pytest.approx(oracle.path_length(best, dist))


def test_the_improved_order_is_a_no_longer_permutation(oracle):
    rng = np.random.default_rng(11)
    for _ in range(10):
        dist = distances(rng.uniform(0, 20, (9, 2)))
        start = list(rng.permutation(np.arange(1, 9)))
        better = oracle.improved_order(start, dist)
        assert sorted(better) == list(range(1, 9))
        assert oracle.path_length(better, dist) <= oracle.path_length(start, dist) + 1e-9
        exact = oracle.path_length(oracle.held_karp_order(dist), dist)
        assert oracle.path_length(better, dist) >= exact - 1e-9


def test_the_script_reads_a_quick_folder_as_its_report_does(quick_benchmark):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(quick_benchmark)],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    *seeds, summary = [json.loads(line) for line in out.stdout.splitlines()]
    report = json.loads((quick_benchmark / "report.json").read_text())
    (curves,) = report["curves"]
    (time_target,) = [c for c in curves["curve_targets"] if "seeds_met" in c]
    assert summary["seeds"] == len(seeds) == time_target["seeds_compared"] == 1
    assert summary["met"] == time_target["seeds_met"]
    (seed,) = seeds
    assert seed["world"] == "hallway" and seed["seed"] == 0
    # The capped angle run reaches frontier's share (16 views on the hallway).
    assert seed["views"] > 1 and seed["exact"]
    # The ground truth's paths are the robot's own, or a little shorter where its map had
    # not yet shown a shortcut.
    assert seed["as_taken_on_truth_s"] <= seed["angle_s"] + 0.1
    assert seed["as_taken_on_truth_s"] >= 0.95 * seed["angle_s"]
    assert seed["best_order_s"] <= seed["as_taken_on_truth_s"]
    assert summary["met_in_best_order"] >= summary["met"]


def test_a_folder_without_runs_is_named(tmp_path):
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode != 0 and "holds no one-robot seed" in done.stderr
    assert "Traceback" not in done.stderr
