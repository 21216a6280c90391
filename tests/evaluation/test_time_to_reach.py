"""examples/07_time_to_reach.py: the time target split into panoramas and drive, on hand-made
runs with known answers and end to end on a real benchmark folder."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "07_time_to_reach.py"


@pytest.fixture(scope="module")
def script(example):
    return example(SCRIPT.name)


def test_a_seed_splits_into_panoramas_and_drive(script):
    """Frontier: 4 panoramas (144 s of capture) in 200 s, so 56 s of drive, ending at 0.3.
    Angle reaches 0.3 at its third panorama, at 150 s: 108 s of capture, 42 s of drive."""
    frontier = {"world": "w", "seed": 0, "panoramas": 4, "curve_all": [1.0, 0.7, 0.5, 0.4, 0.3],
                "curve_t": [36.0, 90.0, 140.0, 200.0], "curve_end_s": 200.0}  # fmt: skip
    angle = {"world": "w", "seed": 0, "panoramas": 5, "curve_all": [1.0, 0.6, 0.45, 0.3, 0.2, 0.1],
             "curve_t": [36.0, 80.0, 150.0, 230.0, 300.0], "curve_end_s": 300.0}  # fmt: skip
    line = script.seed_line(angle, frontier)
    assert line["reaches_s"] == 150.0 and line["met"]
    assert line["panoramas_to_share"] == 3
    assert line["panoramas"] == pytest.approx(3 / 4)
    assert line["drive"] == pytest.approx(42 / 56, abs=1e-4)
    assert line["frontier_drive_share"] == pytest.approx(56 / 200)
    late = {**angle, "curve_t": [36.0, 120.0, 210.0, 250.0, 300.0]}
    assert not script.seed_line(late, frontier)["met"]  # 210 s > 200 s
    never = {**angle, "curve_all": [1.0, 0.9, 0.8, 0.7, 0.6, 0.5]}
    assert script.seed_line(never, frontier)["drive"] is None


def test_the_curves_split_into_unseen_and_poorly_imaged_segments(script):
    """All 30 % = 20 % unseen + 10 % seen under 20 px, which is 12.5 % of the 80 % seen."""
    summary = {"curve_all": [1.0, 0.3], "curve_seen": [None, 0.125]}
    unseen, poor = script.unseen_and_poor(summary, 1)
    assert (unseen, poor) == (pytest.approx(0.2), pytest.approx(0.1))
    assert script.unseen_and_poor(summary, 0) == (1.0, 0.0)  # nothing seen yet


def test_the_drive_splits_into_exploring_and_refining_hops(script):
    """Angle's captures at 36, 80, 150, 230 and 300 s: hops of 8, 34, 44 and 34 s of drive.
    Refining from its fourth panorama (first = 3): 2 exploring hops (42 s) and 2 refining
    ones (78 s). Frontier's at 36, 90, 140 and 200 s: 3 hops, 18 + 14 + 24 = 56 s."""
    frontier = {"world": "w", "seed": 0, "panoramas": 4, "curve_all": [1.0, 0.7, 0.5, 0.4, 0.3],
                "curve_seen": [None, 0.1, 0.1, 0.1, 0.1],
                "curve_t": [36.0, 90.0, 140.0, 200.0], "curve_end_s": 200.0}  # fmt: skip
    angle = {"world": "w", "seed": 0, "panoramas": 5, "curve_all": [1.0, 0.6, 0.45, 0.3, 0.2, 0.1],
             "curve_seen": [None, 0.1, 0.1, 0.1, 0.1, 0.05],
             "curve_t": [36.0, 80.0, 150.0, 230.0, 300.0], "curve_end_s": 300.0}  # fmt: skip
    line = script.seed_line(angle, frontier)
    script.exploration_end(line, angle, frontier, 3)
    assert (line["exploring_hops"], line["exploring_drive_s"]) == (2, pytest.approx(42.0))
    assert (line["refining_hops"], line["refining_drive_s"]) == (2, pytest.approx(78.0))
    assert (line["frontier_hops"], line["frontier_hop_drive_s"]) == (3, pytest.approx(56.0))
    summary = script.summary_line([line])
    assert summary["drive_per_hop_s"] == {"exploring": 21.0, "refining": 39.0, "frontier": 18.67}
    assert summary["exploring_drive_over_frontier"] == pytest.approx(42 / 56, abs=1e-3)
    never = dict(line)
    script.exploration_end(never, angle, frontier, None)  # it never refined
    assert (never["exploring_hops"], never["refining_hops"]) == (4, 0)
    assert never["exploring_drive_s"] == pytest.approx(120.0)


def test_the_script_reads_a_benchmark_folder_and_runs_its_missions_again(quick_benchmark):
    """--phases runs the folder's angle mission again; it must take the folder's panoramas
    (the script refuses otherwise), and the phase split counts the seed once."""
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(quick_benchmark), "--phases", "--jobs", "1"],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    *seeds, summary = [json.loads(line) for line in out.stdout.splitlines()]
    angle = json.loads((quick_benchmark / "runs/hallway-1r/angle/seed0/summary.json").read_text())
    (seed,) = seeds
    assert seed["world"] == "hallway" and seed["seed"] == 0
    assert seed["frontier_s"] > 0
    k = seed["panoramas_to_share"]  # the hallway's angle run gets there within 24
    assert angle["curve_all"][k] <= seed["frontier_share"] < angle["curve_all"][k - 1]
    assert seed["reaches_s"] == angle["curve_t"][k - 1]
    first = seed["first_refining_panorama"]
    assert first is None or 1 <= first <= angle["panoramas"]
    assert seed["exploring_panoramas"] == (angle["panoramas"] if first is None else first)
    assert seed["while_exploring"] == (k <= seed["exploring_panoramas"])
    groups = summary["while_exploring"]["seeds"] + summary["after_exploring"]["seeds"]
    assert summary["seeds"] == groups == 1
    assert summary["met"] == int(seed["met"])
    assert seed["exploring_hops"] + seed["refining_hops"] == angle["panoramas"] - 1
    assert summary["drive_per_hop_s"]["exploring"] > 0


def test_the_script_names_a_folder_without_runs(tmp_path):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2
    assert "has no one-robot angle and frontier runs" in out.stderr
    assert "Traceback" not in out.stderr
