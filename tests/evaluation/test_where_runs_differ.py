"""examples/10_where_runs_differ.py: two planners' runs scored at the same number of
panoramas, on a real `vantage benchmark --quick` folder (the hallway, seed 0)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from server.evaluation.report import score_captures
from server.worlds.world import load_world

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "10_where_runs_differ.py"


@pytest.fixture(scope="module")
def script(example):
    return example(SCRIPT.name)


@pytest.fixture(scope="module")
def hallway_runs(quick_benchmark):
    (run,) = quick_benchmark.glob("runs/hallway-*")
    return run


def test_the_shares_are_the_runs_own_curves_and_the_differences_add_up(script, hallway_runs):
    world = load_world("hallway")
    runs = {p: script.load_run(hallway_runs, p, 0) for p in ("angle", "frontier")}
    k = min(len(doc["captures"]) for doc, _ in runs.values()) - 1
    line = script.compare(world, {p: doc for p, (doc, _) in runs.items()}, k)["line"]
    pixels = {}
    for planner, (doc, summary) in runs.items():
        assert line[planner]["share_all_unseen_or_under"] == round(summary["curve_all"][k], 4)
        assert line[planner]["mission_s"] == round(doc["captures"][k - 1]["t"], 1)
        pixels[planner] = score_captures(world, script.first(doc, k))[1]
    good_a, good_f = pixels["angle"] >= 20, pixels["frontier"] >= 20
    assert line["well_imaged_only_by_angle"] == np.count_nonzero(good_a & ~good_f)
    assert line["well_imaged_only_by_frontier"] == np.count_nonzero(good_f & ~good_a)
    # What each images well is what both do plus what only it does.
    both = np.count_nonzero(good_a & good_f)
    assert good_a.sum() == both + line["well_imaged_only_by_angle"]
    assert line["well_imaged_only_by_angle"] + line["well_imaged_only_by_frontier"] > 0


def test_a_run_beside_itself_differs_nowhere(script, hallway_runs):
    doc, _ = script.load_run(hallway_runs, "angle", 0)
    scored = script.compare(load_world("hallway"), {"angle": doc, "again": doc}, 5)
    assert scored["line"]["well_imaged_only_by_angle"] == 0
    assert scored["line"]["well_imaged_only_by_again"] == 0
    _, paths, only_a, only_b = scored["draw"]
    assert np.array_equal(paths[0], paths[1]) and len(paths[0]) == 5
    assert not only_a.any() and not only_b.any()


def test_the_script_draws_the_plan_and_names_a_missing_run(hallway_runs, tmp_path):
    figure = tmp_path / "differ.png"
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--run", str(hallway_runs), "--panoramas", "4",
         "--out", str(figure)],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    line = json.loads(out.stdout)
    assert line["panoramas"] == 4 and line["figure"] == str(figure)
    g = load_world("hallway").geometry
    with Image.open(figure) as image:
        assert image.width % g.cols == 0 and image.width // g.cols >= 2
    missing = subprocess.run(
        [sys.executable, str(SCRIPT), "--run", str(hallway_runs), "--seed", "7"],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert missing.returncode != 0 and "no finished angle run for seed 7" in missing.stderr
    assert "Traceback" not in missing.stderr
