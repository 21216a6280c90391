"""examples/05_refine_lift_bar.py: its pieces, its cut, and the script end to end on a real
benchmark folder."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from server.evaluation.metric import WallSegments

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "05_refine_lift_bar.py"


@pytest.fixture(scope="module")
def lift_bar(example):
    return example(SCRIPT.name)


def test_decimetre_pieces_keep_centre_normal_and_line_at_10_cm(lift_bar):
    pieces = WallSegments(
        np.array([[0.0, 1.0], [2.0, 0.0], [5.0, 5.0]]),
        np.array([[0.05, 1.0], [2.0, 0.1], [5.0, 5.03]]),
        np.array([[0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]]),
    )
    out = lift_bar.decimetre_pieces(pieces)
    np.testing.assert_allclose(out.length_m, 0.1)
    np.testing.assert_allclose(out.centre, pieces.centre)
    np.testing.assert_array_equal(out.normal, pieces.normal)
    np.testing.assert_allclose(out.p0[:, 1], [1.0, 0.0, 4.965])  # on each piece's own line
    np.testing.assert_allclose(out.p0[:, 0], [-0.025, 2.0, 5.0])


def test_the_cut_keeps_the_captures_before_the_first_refining_decision_under_the_bar(lift_bar):
    run = {"panoramas": 6, "lifts": [None, None, (9, 4), (5, 1), (2, 0), None]}
    assert lift_bar.cut(run, 0, 1) == 6  # no map lift under 1: the whole run
    assert lift_bar.cut(run, 0, 3) == 5  # the fifth decision (lift 2) stops: 5 captures
    assert lift_bar.cut(run, 0, 6) == 4
    assert lift_bar.cut(run, 1, 2) == 4  # per decimetre, the fourth decision (1) stops
    assert lift_bar.cut(run, 1, 5) == 3


def test_the_script_scores_every_bar_and_a_higher_bar_never_keeps_more(quick_benchmark):
    """A --quick benchmark (hallway, one seed) as the folder: its frontier and occupancy
    runs are finished missions; the script's own angle run is a full one."""
    bench = quick_benchmark
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(bench), "--worlds", "hallway",
         "--seeds", "1", "--bars", "1", "4", "40", "--workers", "1"],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    summaries = [line for line in lines if "worlds" in line]
    assert [(s["lift"], s["bar"]) for s in summaries] == [
        ("none (the default)", None),
        *[(lift, bar) for lift in ("map", "decimetre") for bar in (1, 4, 40)],
    ]
    default = summaries[0]["mean_panoramas"]
    for lift in ("map", "decimetre"):
        kept = [s["mean_panoramas"] for s in summaries if s["lift"] == lift]
        assert default >= kept[0] >= kept[1] >= kept[2]
    # No view lifts 40 segments: refining stops at its first decision, exploration stays.
    assert summaries[3]["mean_panoramas"] < default
    assert summaries[3]["mean_seen_pct"] > summaries[0]["mean_seen_pct"]


def test_the_script_names_a_folder_without_the_world(tmp_path):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(tmp_path), "--worlds", "hallway"],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2
    assert "no --bench folder has one-robot frontier and occupancy runs of hallway" in out.stderr
    assert "Traceback" not in out.stderr
