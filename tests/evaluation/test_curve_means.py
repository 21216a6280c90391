"""examples/09_curve_means.py: a planner's mean curves in two benchmark folders, on
hand-made runs with known answers."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "09_curve_means.py"
RUN = {"world": "w", "robots": 1, "planner": "angle", "seed": 0}
# Two panoramas, at 36 and 100 s, in a 120 s run: 100 % unseen, then 50 %, then 20 %.
SHORT = {**RUN, "curve_all": [1.0, 0.5, 0.2], "curve_t": [36.0, 100.0], "curve_end_s": 120.0}
# Three, at 36, 90 and 150 s, in 200 s: 100, 60, 30, then 10 %.
LONG = {**RUN, "curve_all": [1.0, 0.6, 0.3, 0.1], "curve_t": [36.0, 90.0, 150.0],
        "curve_end_s": 200.0}  # fmt: skip


@pytest.fixture(scope="module")
def script(example):
    return example(SCRIPT.name)


def folder(root: Path, summary: dict) -> Path:
    run = root / "runs" / "w-1r" / "angle" / "seed0"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps(summary))
    return root


def test_a_finished_run_keeps_its_final_share():
    """The script's means are the report's: curve_to (by panoramas) and time_mean_to."""
    from server.evaluation.curves import curve_to, time_mean_to

    assert curve_to(SHORT, 3)[1:].mean() == pytest.approx((0.5 + 0.2 + 0.2) / 3)
    # 36 s at 100 %, 64 s at 50 %, then 100 s at 20 %, over 200 s.
    assert time_mean_to(SHORT, 200.0) == pytest.approx((36 + 32 + 20) / 200)
    # Cut at 80 s: 36 s at 100 %, 44 s at 50 %.
    assert time_mean_to(SHORT, 80.0) == pytest.approx((36 + 22) / 80)


def test_two_folders_compare_over_the_same_horizon(script, tmp_path):
    """Both over 3 panoramas and 200 s: the setting (SHORT) at 30 % and 44 %, the default
    (LONG) at 33.3 % and (36 + 0.6 x 54 + 0.3 x 60 + 0.1 x 50) / 200 = 45.7 %."""
    variant, default = folder(tmp_path / "v", SHORT), folder(tmp_path / "d", LONG)
    (line,) = script.compare(variant, default, "angle")
    assert (line["horizon_panoramas"], line["horizon_s"]) == (3, 200.0)
    assert line["variant_panoramas_pp"] == pytest.approx(30.0)
    assert line["variant_time_pp"] == pytest.approx(44.0)
    assert line["default_panoramas_pp"] == pytest.approx(100 / 3, abs=1e-3)
    assert line["default_time_pp"] == pytest.approx(45.7)
    summary = script.summary_line([line])
    assert summary == {"plans": 1, "panoramas_pp": -3.33, "lower_by_panoramas": 1,
                       "time_pp": -1.7, "lower_by_time": 1}  # fmt: skip
    assert script.compare(variant, default, "occupancy") == []


def test_the_script_names_folders_without_the_planners_runs(tmp_path):
    variant = folder(tmp_path / "v", SHORT)
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--bench", str(variant), "--against", str(tmp_path / "d"),
         "--planner", "angle"],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2
    assert "no world has angle runs in both" in out.stderr and "Traceback" not in out.stderr


def test_stored_summaries_keep_finished_runs_of_the_planners_asked(tmp_path):
    from server.evaluation.runs import stored_runs, stored_summaries

    root = folder(tmp_path / "b", SHORT)
    failed = root / "runs" / "w-1r" / "angle" / "seed1"
    failed.mkdir()
    (failed / "summary.json").write_text(json.dumps({**RUN, "seed": 1, "error": "crashed"}))
    other = root / "runs" / "w-1r" / "frontier" / "seed0"
    other.mkdir(parents=True)
    (other / "summary.json").write_text(json.dumps({**LONG, "planner": "frontier"}))
    assert stored_summaries(root, ("angle",)) == [SHORT]
    assert [s["planner"] for s in stored_summaries(root, ("angle", "frontier"))] == [
        "angle", "frontier",
    ]  # fmt: skip
    assert stored_runs(root, ("frontier",)) == [(other, {**LONG, "planner": "frontier"})]


def test_one_robot_pairs_match_each_angle_seed_with_its_frontier_run(tmp_path):
    """Seed 0 has both planners; seed 1 has no frontier run; the 5-robot team's pair and a
    failed frontier run are left out."""
    from server.evaluation.runs import one_robot_pairs

    def put(key, planner, seed, **extra):
        run = tmp_path / "runs" / key / planner / f"seed{seed}"
        run.mkdir(parents=True)
        summary = {**RUN, "planner": planner, "seed": seed, **extra}
        (run / "summary.json").write_text(json.dumps(summary))
        return run, summary

    angle_dir, angle = put("w-1r", "angle", 0)
    _, frontier = put("w-1r", "frontier", 0)
    put("w-1r", "angle", 1)
    put("w-1r", "angle", 2)
    put("w-1r", "frontier", 2, error="crashed")
    put("w-5r", "angle", 0, robots=5)
    put("w-5r", "frontier", 0, robots=5)
    assert one_robot_pairs(tmp_path) == [(angle_dir, angle, frontier)]
