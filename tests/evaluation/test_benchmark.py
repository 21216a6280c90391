"""`vantage benchmark`: seeds, aggregation over seeds, the matched augmented count, the
report's tables, the quality curves, a real tiny run, and one-line CLI errors."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from server.evaluation.aggregate import PLANNER_LABEL, aggregate, matched_counts, spread, targets
from server.evaluation.benchmark import first_runs, follow_up, run_benchmark
from server.evaluation.benchmark_report import table_targets, write_benchmark_report
from server.evaluation.curves import quality_curves, worst_gap
from server.evaluation.metric import quality_curve
from server.evaluation.report import curve_fields, score_captures
from server.evaluation.runs import (
    NOT_RUN,
    START_JITTER_M,
    RunSpec,
    WorldSpec,
    run_one,
    seeded_starts,
)
from server.missions.parameters import parse_option
from server.worlds.world import check_starts, load_world

VANTAGE = Path(sys.executable).with_name("vantage")
EDGES = [0, 5, 10, 15, 20, 30, 40, 60, 80, 120, 160, 240]


def summary(world="w", planner="angle", seed=0, panoramas=10, share=0.1, robots=1, **kw):
    """A run summary as run_one returns it, with hand-picked numbers."""
    counts = [0] * len(EDGES)
    counts[2], counts[6] = 1, 9  # 10 seen: 10 % under 20 px
    return {
        "world": world,
        "robots": robots,
        "planner": planner,
        "seed": seed,
        "starts": [[0.0, 0.0]],
        "panoramas": panoramas,
        "area_known_m2": 100.0 + seed,
        "reachable_free_m2": 110.0,
        "path_length_m": 20.0,
        "termination": "no reachable frontier",
        "share_seen_under_threshold": share,
        "share_all_unseen_or_under": share + 0.05,
        "histogram_edges_px": EDGES,
        "histogram_counts": counts,
        "well_imaged_per_panorama": 5.0,
        "wall_seconds": 1.0,
        **kw,
    }


def test_spread_is_mean_and_sample_sd_over_seeds():
    s = spread([0.1, 0.2, 0.3])
    assert s["n"] == 3 and s["mean"] == pytest.approx(0.2) and s["sd"] == pytest.approx(0.1)
    assert (s["min"], s["max"]) == (0.1, 0.3)
    assert spread([0.4])["sd"] == 0.0
    assert spread([None, 2.0])["n"] == 1 and spread([]) is None


def test_aggregate_averages_each_world_and_planner_over_seeds():
    runs = [summary(seed=k, share=v, panoramas=p) for k, v, p in ((0, 0.1, 10), (1, 0.2, 12))]
    runs += [summary(planner="frontier", seed=k, share=0.4, panoramas=6) for k in (0, 1)]
    runs.append(summary(planner="frontier", seed=2, error="RuntimeError: boom"))
    rows = {r["planner"]: r for r in aggregate(runs)}
    angle, frontier = rows["angle"], rows["frontier"]
    assert angle["share_seen"]["mean"] == pytest.approx(0.15)
    assert angle["share_seen"]["sd"] == pytest.approx(math.sqrt(0.005))
    assert angle["panoramas"]["mean"] == 11 and angle["area_known_m2"]["mean"] == 100.5
    assert frontier["seeds"] == [0, 1] and frontier["failed"][0]["seed"] == 2
    # 25 pp less blind-spot share for 5 more panoramas than frontier: 50 pp per 10.
    assert angle["saved_pp_per_10_extra_panoramas"] == pytest.approx(50.0)
    assert frontier["saved_pp_per_10_extra_panoramas"] is None
    assert angle["histogram_share_mean"][2] == pytest.approx(0.1)


def test_targets_compare_angle_with_frontier_and_augmented():
    runs = [
        summary(world="hallway", planner="angle", share=0.10),
        summary(world="hallway", planner="frontier", share=0.14),
        summary(world="hallway", planner="augmented-frontier", share=0.12),
    ]
    checks = {c["target"]: c for c in targets(aggregate(runs))}
    assert checks["angle <= 11.4 % of seen"]["met"]
    assert not checks["angle <= 0.7 x frontier"]["met"]  # 0.10 > 0.7 * 0.14
    assert checks["angle <= 0.7 x frontier"]["bound"] == pytest.approx(0.098)
    assert checks["angle < augmented frontier"]["met"]


def test_targets_compare_angle_with_occupancy_and_twice_frontiers_panoramas():
    runs = [
        summary(world="office", planner="angle", seed=0, share=0.03, panoramas=30, robots=5),
        summary(world="office", planner="angle", seed=1, share=0.03, panoramas=50, robots=5),
        summary(world="office", planner="frontier", seed=0, share=0.05, panoramas=20, robots=5),
        summary(world="office", planner="frontier", seed=1, share=0.05, panoramas=20, robots=5),
        summary(world="office", planner="occupancy", seed=0, share=0.02, robots=5),
        summary(world="office", planner="occupancy", seed=1, share=0.02, robots=5),
    ]
    checks = {c["target"]: c for c in targets(aggregate(runs))}
    assert not checks["angle < occupancy CSQMI"]["met"]
    count = checks["angle panoramas <= 2 x frontier's"]
    assert (count["value"], count["bound"], count["met"]) == (40, 40, True)
    assert (count["seeds_met"], count["seeds_compared"], count["unit"]) == (1, 2, "panoramas")
    md_rows = table_targets(list(checks.values()))
    assert (
        "| office | 5 | angle panoramas <= 2 x frontier's | 40.0 | 40.0 | 2 | yes | 1 of 2 |"
        in md_rows
    )


def test_targets_count_the_single_seeds_that_meet_them_too():
    shares = {"angle": (0.10, 0.02), "frontier": (0.14, 0.14), "augmented-frontier": (0.12, 0.01)}
    runs = [
        summary(world="hallway", planner=p, seed=k, share=v)
        for p, values in shares.items()
        for k, v in enumerate(values)
    ]
    checks = {c["target"]: c for c in targets(aggregate(runs))}
    ratio, aug = checks["angle <= 0.7 x frontier"], checks["angle < augmented frontier"]
    assert ratio["met"] and (ratio["seeds_met"], ratio["seeds_compared"]) == (1, 2)
    assert aug["met"] and (aug["seeds_met"], aug["seeds_compared"]) == (1, 2)
    assert checks["angle <= 11.4 % of seen"]["seeds_met"] == 2


def test_the_hallway_count_is_read_at_the_end_of_the_run():
    """The paper's 11 panoramas are its whole run: a run that goes on past 16 misses the
    count, whatever its share after 16."""
    runs = [
        summary(world="hallway", planner="angle", seed=k, share=0.01, panoramas=p)
        for k, p in ((0, 15), (1, 30))
    ]
    checks = {c["target"]: c for c in targets(aggregate(runs))}
    count = checks["angle panoramas <= 16 at its end"]
    assert (count["value"], count["bound"], count["met"]) == (22.5, 16, False)
    assert (count["seeds_met"], count["seeds_compared"], count["unit"]) == (1, 2, "panoramas")
    assert checks["angle <= 11.4 % of seen"]["met"]
    only_office = [summary(world="office", planner="angle", panoramas=30)]
    assert not any("at its end" in c["target"] for c in targets(aggregate(only_office)))


def test_matched_counts_flag_an_augmented_run_off_the_angle_count():
    runs = [summary(seed=0, panoramas=11), summary(seed=1, panoramas=9)]
    runs += [summary(planner="augmented-frontier", seed=0, panoramas=11)]
    runs += [summary(planner="augmented-frontier", seed=1, panoramas=8)]
    assert [m["ok"] for m in matched_counts(runs)] == [True, False]


def test_augmented_frontier_waits_for_angle_and_frontier_and_takes_angles_count():
    spec = WorldSpec("lab", "lab", 1)
    angle = RunSpec(spec, "angle", 1, ((-2.0, 0.0),))
    by_key = {("lab", 1, "angle", 1): angle}
    both = ("angle", "frontier", "augmented-frontier")
    done = summary(world="lab", planner="angle", seed=1, panoramas=13)
    assert follow_up(done, by_key, both, {("lab", 1, 1, "angle"): 13}) is None  # no frontier yet
    finished = {("lab", 1, 1, "angle"): 13, ("lab", 1, 1, "frontier"): 5}
    frontier = summary(world="lab", planner="frontier", seed=1, panoramas=5)
    extra = follow_up(frontier, by_key, both, finished)
    assert (extra.planner, extra.match_panoramas, extra.starts) == (
        "augmented-frontier",
        13,
        angle.starts,
    )
    without_frontier = ("angle", "augmented-frontier")
    assert follow_up(done, by_key, without_frontier, {("lab", 1, 1, "angle"): 13}).seed == 1
    assert follow_up(done, by_key, ("angle", "frontier"), finished) is None
    failed = {("lab", 1, 1, "angle"): None, ("lab", 1, 1, "frontier"): 5}
    assert follow_up(frontier, by_key, both, failed) is None


def test_first_runs_hold_no_augmented_and_put_the_big_world_first():
    worlds = [WorldSpec("lab", "lab", 1), WorldSpec("hallway", "hallway", 1)]
    runs = first_runs(worlds, ("angle", "frontier", "augmented-frontier"), 2)
    assert len(runs) == 2 * 2 * 2 and all(r.planner != "augmented-frontier" for r in runs)
    assert (runs[0].world.label, runs[0].planner) == ("hallway", "angle")


def test_seed_zero_keeps_the_default_starts_and_others_move_them_a_little():
    world = load_world("office")
    assert seeded_starts(world, 5, 0) == tuple(world.starts[:5])
    moved = seeded_starts(world, 5, 1)
    assert moved == seeded_starts(world, 5, 1) != seeded_starts(world, 5, 2)
    check_starts(world, moved)
    for (x, y), (x0, y0) in zip(moved, world.starts, strict=False):
        assert 0 < math.hypot(x - x0, y - y0) <= START_JITTER_M + 1e-3


@pytest.fixture(scope="module")
def lab_benchmark(tmp_path_factory):
    """A real benchmark of the lab world: 1 seed, all four planners, in this process."""
    root = tmp_path_factory.mktemp("bench")
    runs = run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1, root=root, jobs=1)
    return root, runs


def test_a_real_run_matches_augmented_to_angle_and_reuses_finished_folders(lab_benchmark):
    root, runs = lab_benchmark
    by_planner = {s["planner"]: s for s in runs}
    assert set(by_planner) == {"angle", "occupancy", "frontier", "augmented-frontier"}
    assert not any("error" in s for s in runs)
    augmented = by_planner["augmented-frontier"]
    assert augmented["panoramas"] == augmented["matched_panoramas"]
    assert augmented["panoramas"] == by_planner["angle"]["panoramas"]
    assert augmented["frontier_panoramas"] == by_planner["frontier"]["panoramas"]
    aug_metrics = json.loads(
        (root / "runs/lab-1r/augmented-frontier/seed0/metrics.json").read_text()
    )
    assert aug_metrics["frontier_drive_reused"] is True
    folder = root / "runs" / "lab-1r" / "angle" / "seed0"
    assert {"captures.json", "metrics.json", "report.json", "summary.json"} <= {
        p.name for p in folder.iterdir()
    }
    again = run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1, root=root, jobs=1)
    assert all(s["reused"] for s in again)
    strip = lambda s: {k: v for k, v in s.items() if k != "reused"}  # noqa: E731
    assert sorted(map(json.dumps, map(strip, again))) == sorted(map(json.dumps, map(strip, runs)))


def test_set_options_reach_only_the_planners_that_read_them(lab_benchmark, tmp_path):
    root, runs = lab_benchmark
    copy = tmp_path / "set"
    shutil.copytree(root, copy)
    never = {"refine_reward": 1e9}  # explore only: the angle runs end differently
    redone = run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1, root=copy, jobs=1, options=never)
    by_planner = {s["planner"]: s for s in redone}
    for planner in ("angle", "occupancy"):
        assert by_planner[planner]["settings"]["planner_options"]["refine_reward"] == 1e9
        assert not by_planner[planner]["reused"]
    assert "refine threshold 1e+09 nats" in by_planner["angle"]["termination"]
    # frontier reads no such option
    assert "refine_reward" not in by_planner["frontier"]["settings"]["planner_options"]
    assert by_planner["frontier"]["reused"]
    default = next(s for s in runs if s["planner"] == "angle")
    assert "refine threshold 35 nats" in default["termination"]
    # The defaults again: the folders now hold the --set runs, so the CSQMI runs are redone.
    again = {s["planner"]: s for s in run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1,
                                                    root=copy, jobs=1)}  # fmt: skip
    assert not again["angle"]["reused"]
    assert again["angle"]["settings"]["planner_options"]["refine_reward"] == 35.0


def test_a_run_made_before_its_planners_defaults_changed_is_made_again(lab_benchmark, tmp_path):
    """A summary whose settings do not record the planner's options was made with the
    defaults of its day (before 2026-12-24: plain layers, refine bar 90), so it is not reused."""
    root, _ = lab_benchmark
    copy = tmp_path / "old"
    shutil.copytree(root, copy)
    summary = copy / "runs" / "lab-1r" / "angle" / "seed0" / "summary.json"
    doc = json.loads(summary.read_text())
    del doc["settings"]["planner_options"]
    summary.write_text(json.dumps(doc))
    again = {s["planner"]: s for s in run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1,
                                                    root=copy, jobs=1)}  # fmt: skip
    assert not again["angle"]["reused"]
    assert again["frontier"]["reused"] and again["occupancy"]["reused"]
    assert again["angle"]["settings"]["planner_options"]["opaque_walls"] is True


def test_a_run_made_before_an_option_was_added_at_its_old_behaviour_is_reused(
    lab_benchmark, tmp_path
):
    """explore_nearest came at None, which explores as before, so a summary that does not
    record it is reused; one that does not record opaque_walls (PREDATED: it ran without)
    is made again, and so is one that records explore_nearest at another value."""
    root, _ = lab_benchmark
    copy = tmp_path / "old"
    shutil.copytree(root, copy)
    seed0 = copy / "runs" / "lab-1r"

    def edit(planner, change):
        path = seed0 / planner / "seed0" / "summary.json"
        doc = json.loads(path.read_text())
        change(doc["settings"]["planner_options"])
        path.write_text(json.dumps(doc))

    edit("angle", lambda o: o.pop("explore_nearest"))
    edit("occupancy", lambda o: o.pop("opaque_walls"))
    edit("frontier", lambda o: o.update(explore_nearest=None))  # frontier does not read it
    again = {s["planner"]: s for s in run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1,
                                                    root=copy, jobs=1)}  # fmt: skip
    assert again["angle"]["reused"] and not again["occupancy"]["reused"]
    assert not again["frontier"]["reused"]
    assert "explore_nearest" not in again["angle"]["settings"]["planner_options"]  # as it was
    edit("angle", lambda o: o.update(explore_nearest=2))
    again = run_benchmark([WorldSpec("lab", "lab", 1)], seeds=1, root=copy, jobs=1)
    assert not next(s for s in again if s["planner"] == "angle")["reused"]


def test_augmented_from_the_saved_drive_equals_driving_again(lab_benchmark, tmp_path):
    root, runs = lab_benchmark
    saved = next(s for s in runs if s["planner"] == "augmented-frontier")
    spec = RunSpec(
        WorldSpec("lab", "lab", 1), "augmented-frontier", 0, tuple(map(tuple, saved["starts"])),
        saved["matched_panoramas"],
    )  # fmt: skip
    fresh = run_one(spec, tmp_path)
    assert not json.loads((spec.folder(tmp_path) / "metrics.json").read_text())[
        "frontier_drive_reused"
    ]
    read = lambda r: json.loads((spec.folder(r) / "captures.json").read_text())  # noqa: E731
    assert read(tmp_path) == read(root)
    assert fresh["share_seen_under_threshold"] == saved["share_seen_under_threshold"]


def test_report_only_collects_finished_runs_and_lists_the_missing(lab_benchmark):
    root, runs = lab_benchmark
    collected = run_benchmark([WorldSpec("lab", "lab", 1)], seeds=2, root=root, report_only=True)
    done = {(s["planner"], s["seed"]) for s in collected if "error" not in s}
    missing = {(s["planner"], s["seed"]) for s in collected if s.get("error") == NOT_RUN}
    assert done == {(s["planner"], 0) for s in runs}
    assert missing == {(p, 1) for p in ("angle", "occupancy", "frontier", "augmented-frontier")}
    assert not (root / "runs" / "lab-1r" / "angle" / "seed1").exists()


def section(md: str, title: str) -> str:
    return md.split(title, 1)[1].split("\n## ", 1)[0]


def row(table: str, prefix: str) -> str:
    return next(line for line in table.splitlines() if line.startswith(prefix))


def test_the_report_tables_carry_the_runs_numbers(lab_benchmark):
    root, runs = lab_benchmark
    doc = write_benchmark_report(runs, root, {"command": "vantage benchmark --worlds lab"})
    md = (root / "report.md").read_text()
    table1, blind = section(md, "## Table 1"), section(md, "## Blind spots")
    for s in runs:
        prefix = f"| lab | 1 | {PLANNER_LABEL[s['planner']]} |"
        area_row, blind_row = row(table1, prefix), row(blind, prefix)
        assert f"| {s['area_known_m2']:.1f} |" in area_row
        assert f"| {s['panoramas']:.1f} |" in area_row
        assert f"| {100 * s['share_seen_under_threshold']:.1f} % |" in blind_row
        assert f"| {100 * s['share_all_unseen_or_under']:.1f} % |" in blind_row
    assert {c["target"] for c in doc["targets"]} == {
        "angle <= 0.7 x frontier",
        "angle < augmented frontier",
        "angle < occupancy CSQMI",
        "angle panoramas <= 2 x frontier's",
    }
    for name in ("lab-1r_histograms.png", "lab-1r_maps.png", "efficiency.png"):
        assert (root / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((root / "report.json").read_text())["rows"] == json.loads(
        json.dumps(doc["rows"])
    )


def test_the_paper_figures_stand_beside_ours_with_the_spread(tmp_path):
    runs = [
        summary(world="hallway", planner="frontier", seed=k, share=v)
        for k, v in enumerate((0.2, 0.3, 0.4))
    ]
    runs.append(summary(world="hallway", planner="angle", share=0.05, panoramas=11))
    write_benchmark_report(runs, tmp_path, {"command": "x"})
    md = (tmp_path / "report.md").read_text()
    frontier = row(section(md, "## Blind spots"), "| hallway | 1 | frontier |")
    assert "| 30.0 ± 10.0 % | 33.5 % |" in frontier
    angle = row(section(md, "## Table 1"), "| hallway | 1 | angle-aware |")
    assert "| 100.0 | 110.9 | 11.0 | 11 |" in angle
    assert "| hallway | 1 | angle <= 0.7 x frontier | 5.0 % | 21.0 % | 1 | yes | 1 of 1 |" in md


def vantage(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(VANTAGE), *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def test_the_command_runs_a_process_pool_end_to_end(tmp_path):
    started = time.perf_counter()
    done = vantage(
        "benchmark", "--worlds", "lab", "--seeds", "1", "--jobs", "2", "--quiet",
        "--out", str(tmp_path),
    )  # fmt: skip
    seconds = time.perf_counter() - started
    assert done.returncode == 0, done.stderr
    assert "4 runs (0 failed)" in done.stdout and len(done.stdout.strip().splitlines()) == 1
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["jobs"] == 2 and len(report["runs"]) == 4
    assert "vantage benchmark --worlds lab --seeds 1" in (tmp_path / "report.md").read_text()
    assert [(c["world"], len(c["planners"])) for c in report["curves"]] == [("lab", 4)]
    assert all(len(s["curve_all"]) == s["panoramas"] + 1 for s in report["runs"])
    print(f"lab benchmark, 4 runs on 2 processes: {seconds:.1f} s")
    assert seconds < 60


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (("--worlds", "atlantis"), "atlantis"),
        (("--seeds", "0"), "--seeds"),
        (("--seeds", "two"), "--seeds"),
        (("--seeds", "-1"), "--seeds"),
        (("--worlds", "lab", "hallway", "--robots", "1", "2", "3"), "--robots"),
        (("--worlds", "lab", "--robots", "3"), "--robots"),
        (("--worlds", "lab", "--max-panoramas", "0"), "--max-panoramas"),
        (("--planners", "frontier", "augmented-frontier"), "angle"),
        (("--set", "nope=1"), "'nope'"),
        (("--set", "refine_reward=lots"), "refine_reward takes a number"),
        (("--set", "explore_first=maybe"), "explore_first is true or false"),
        (("--set", "beam_subset=some"), "beam subset must be one of all, independent"),
        (("--set", "tour_stops=9"), "tour stops must be 1-5"),
        (("--set", "explore_order=7"), "explore order must be 1-6 views, got 7"),
        (("--set", "drive_weight=0"), "drive weight must be positive"),
        (("--set", "refine_walls=some"), "refine walls must be one of seen, all"),
        (("--set", "refine_min_lift=0"), "refine min lift must be >= 1"),
        (("--planners", "frontier", "--set", "refine_reward=75"), "none of the planners"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, names):
    done = vantage("benchmark", *args, "--out", str(tmp_path / "out"), timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vantage: error:") and names in lines[0]
    assert not (tmp_path / "out").exists()


def test_an_optional_whole_number_option_parses_and_turns_off():
    assert parse_option("refine_min_lift=3") == ("refine_min_lift", 3)
    assert parse_option("refine_min_lift=None") == ("refine_min_lift", None)
    with pytest.raises(ValueError, match=r"refine_min_lift takes a number, got '2\.5'"):
        parse_option("refine_min_lift=2.5")


def test_quick_is_hallway_one_seed_with_a_panorama_budget(tmp_path):
    done = vantage("benchmark", "--quick", "--report-only", "--quiet", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert [(w["label"], w["robots"], w["max_panoramas"]) for w in report["worlds"]] == [
        ("hallway", 1, 24)
    ]
    assert report["seeds"] == 1 and len(report["runs"]) == 4
    assert all(s["error"] == NOT_RUN for s in report["runs"])
    assert (
        report["curves"] == [] and "## Quality curves" not in (tmp_path / "report.md").read_text()
    )


# Quality curves (issue 11).


def test_a_runs_curve_is_the_quality_curve_of_its_time_sorted_captures(lab_benchmark):
    root, runs = lab_benchmark
    world = load_world("lab")
    for s in runs:
        folder = root / "runs" / "lab-1r" / s["planner"] / "seed0"
        doc = json.loads((folder / "captures.json").read_text())
        ordered = sorted(doc["captures"], key=lambda c: c["t"])
        segments, *_ = score_captures(world, {**doc, "captures": []})
        xy = [(c["x"], c["y"]) for c in ordered]
        curve = quality_curve(world.solid, world.geometry, segments, xy)
        assert s["curve_all"] == [round(float(v), 4) for v in curve["all"]]
        assert s["curve_seen"] == [None, *(round(float(v), 4) for v in curve["seen"][1:])]
        assert s["curve_t"] == [c["t"] for c in ordered] and len(s["curve_t"]) == s["panoramas"]
        # The last entry is the run's final share, as its report.json gives it.
        report = json.loads((folder / "report.json").read_text())
        assert s["curve_all"][-1] == report["share_all_unseen_or_under"]
        assert s["curve_seen"][-1] == report["share_seen_under_threshold"]
        assert s["curve_all"][-1] == s["share_all_unseen_or_under"]
        mean = sum(s["curve_all"][1:]) / s["panoramas"]
        assert s["curve_mean_all"] == pytest.approx(mean, abs=5e-5)  # stored to 4 decimals
        assert s["curve_end_s"] >= s["curve_t"][-1] and s["curve_end_s"] >= s["sim_seconds"]
        edges = [0.0, *s["curve_t"], s["curve_end_s"]]
        widths = [b - a for a, b in pairwise(edges)]
        weighted = sum(v * w for v, w in zip(s["curve_all"], widths, strict=True))
        assert s["curve_time_mean_all"] == pytest.approx(weighted / s["curve_end_s"], abs=1e-4)


def test_the_curve_follows_capture_times_not_the_files_order(lab_benchmark):
    """Captures listed out of time order (as several robots' can be) are scored by time."""
    root, runs = lab_benchmark
    world = load_world("lab")
    doc = json.loads((root / "runs/lab-1r/angle/seed0/captures.json").read_text())
    shuffled = {**doc, "captures": doc["captures"][::-1]}
    angle = next(s for s in runs if s["planner"] == "angle")
    fields = curve_fields(world, shuffled, angle["sim_seconds"])
    assert fields["curve_all"] == angle["curve_all"] and fields["curve_t"] == angle["curve_t"]


def test_a_reused_run_from_before_the_curves_gets_them_from_its_captures(lab_benchmark, tmp_path):
    root, runs = lab_benchmark
    for planner in ("angle", "frontier"):
        source = root / "runs" / "lab-1r" / planner / "seed0"
        shutil.copytree(source, tmp_path / "runs" / "lab-1r" / planner / "seed0")
        path = tmp_path / "runs" / "lab-1r" / planner / "seed0" / "summary.json"
        old = {k: v for k, v in json.loads(path.read_text()).items() if not k.startswith("curve")}
        path.write_text(json.dumps(old))
    angle = next(s for s in runs if s["planner"] == "angle")
    spec = RunSpec(WorldSpec("lab", "lab", 1), "angle", 0, tuple(map(tuple, angle["starts"])))
    again = run_one(spec, tmp_path)
    assert again["reused"] and again["curve_all"] == angle["curve_all"]
    assert again["curve_time_mean_all"] == angle["curve_time_mean_all"]
    saved = json.loads((spec.folder(tmp_path) / "summary.json").read_text())
    assert saved["curve_t"] == angle["curve_t"] and saved["wall_seconds"] == angle["wall_seconds"]
    collected = run_benchmark(
        [WorldSpec("lab", "lab", 1)], ("angle", "frontier"), 1, tmp_path, report_only=True
    )
    assert all("error" not in s and s["curve_all"] for s in collected)


def curved(planner, seed, curve, t_s, end_s, **kw):
    """A run summary with hand-picked curves ("seen" taken equal to "all")."""
    return summary(
        world="w", planner=planner, seed=seed, panoramas=len(t_s), share=curve[-1],
        curve_all=curve, curve_seen=[None, *curve[1:]], curve_t=t_s, curve_end_s=end_s,
        **kw,
    )  # fmt: skip


CURVED_RUNS = [
    curved("frontier", 0, [1.0, 0.6, 0.4, 0.2, 0.1], [10.0, 20.0, 30.0, 40.0], 40.0),
    curved("frontier", 1, [1.0, 0.5, 0.3, 0.1], [5.0, 15.0, 25.0], 36.0),
    curved("angle", 0, [1.0, 0.8, 0.5, 0.3, 0.2, 0.1, 0.05], [10.0, 20, 30, 40, 50, 60], 60.0),
    curved("angle", 1, [1.0, 0.7, 0.4, 0.2, 0.1, 0.04], [10.0, 20.0, 30.0, 40.0, 50.0], 50.0),
]


def test_the_mean_curve_keeps_a_finished_runs_final_share_beyond_its_end():
    (world,) = quality_curves(CURVED_RUNS)
    assert (world["reference"], world["reference_panoramas"]) == ("frontier", 3.5)
    assert world["horizon_panoramas"] == 6 and world["horizon_s"] == 60.0
    frontier, angle = world["planners"]["frontier"], world["planners"]["angle"]
    # Frontier's seed 1 finished at 3 panoramas and keeps 0.1 from there on.
    assert frontier["by_panoramas"]["mean"] == [1.0, 0.55, 0.35, 0.15, 0.1, 0.1, 0.1]
    assert frontier["by_panoramas"]["max"] == [1.0, 0.6, 0.4, 0.2, 0.1, 0.1, 0.1]
    assert angle["by_panoramas"]["mean"] == [1.0, 0.75, 0.45, 0.25, 0.15, 0.07, 0.045]
    assert frontier["by_time"]["t_s"] == [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 60.0]
    assert frontier["by_time"]["mean"] == [1.0, 0.75, 0.55, 0.45, 0.35, 0.25, 0.15, 0.1, 0.1]
    # Budgets 25-100 % of frontier's mean finish, 3.5 panoramas: 0.875, 1.75, 2.625 and 3.5.
    budgets = world["at_panoramas"]
    assert [b["panoramas"] for b in budgets] == [1, 2, 3, 4]
    shares = [b["shares"]["frontier"]["mean"] for b in budgets]
    assert shares == pytest.approx([0.55, 0.35, 0.15, 0.1])
    # Mission times 25-100 % of frontier's mean 38 s: 9.5, 19, 28.5 and 38 s.
    assert [t["t_s"] for t in world["at_time"]] == [9.5, 19.0, 28.5, 38.0]
    shares = [t["shares"]["frontier"]["mean"] for t in world["at_time"]]
    assert shares == pytest.approx([0.75, 0.45, 0.25, 0.15])
    assert frontier["mean_all_to_horizon"]["mean"] == pytest.approx(1.35 / 6)
    assert angle["mean_all_to_horizon"]["mean"] == pytest.approx(1.715 / 6)
    # Over 0-60 s, seed 0: 1 for 10 s, then 0.6, 0.4, 0.2 for 10 s each and 0.1 for 20 s;
    # seed 1: 1 for 5 s, 0.5 and 0.3 for 10 s each, 0.1 for 35 s.
    time_mean = frontier["time_mean_all_to_horizon"]
    assert (time_mean["max"], time_mean["min"]) == (pytest.approx(0.4), pytest.approx(0.275))
    # Angle-aware leads frontier by 20 pp after 1 panorama, its worst gap.
    target = world["gap_target"]
    assert (target["pp"], target["panoramas"], target["best_other"]) == (20.0, 1, "frontier")
    assert not target["met"]
    assert frontier["worst_gap"]["pp"] == -5.0 and frontier["worst_gap"]["panoramas"] == 4


def test_the_curve_tables_in_the_report(tmp_path):
    doc = write_benchmark_report(CURVED_RUNS, tmp_path, {"command": "x"})
    md = (tmp_path / "report.md").read_text()
    curves = section(md, "## Quality curves")
    header = "| planner | 1 panorama (25 %) | 2 panoramas (50 %) | 3 panoramas (75 %) |"
    assert header + " 4 panoramas (100 %) |" in curves
    assert "| angle-aware | 75.0 ± 7.1 % | 45.0 ± 7.1 % | 25.0 ± 7.1 % | 15.0 ± 7.1 % |" in curves
    assert "| frontier | 55.0 ± 7.1 % | 35.0 ± 7.1 % | 15.0 ± 7.1 % | 10.0 ± 0.0 % |" in curves
    assert "| planner | 0.2 min (25 %) | 0.3 min (50 %) | 0.5 min (75 %) | 0.6 min (100 %) |" in md
    assert "| frontier | 75.0 ± 35.4 % | 45.0 ± 21.2 % | 25.0 ± 21.2 % | 15.0 ± 7.1 % |" in curves
    gaps = row(curves, "| angle-aware | 5.5 ± 0.7 | 0.9 ± 0.1 | 28.6 ± ")
    assert gaps.endswith("| +20.00 | 1 | frontier |")
    assert "angle-aware within 2 pp of the best other planner" in curves
    assert "**not met**; its worst gap is +20.00 pp" in curves
    assert json.loads((tmp_path / "report.json").read_text())["curves"] == json.loads(
        json.dumps(doc["curves"])
    )
    for name in ("w-1r_curves_panoramas.png", "w-1r_curves_time.png"):
        assert (tmp_path / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"(figures/{name})" in md


def test_the_worst_gap_is_to_the_best_other_planner_at_each_budget():
    means = {
        "angle": np.array([1.0, 0.42, 0.33, 0.20, 0.10]),
        "occupancy": np.array([1.0, 0.40, 0.35, 0.25, 0.25]),
        "frontier": np.array([1.0, 0.60, 0.25, 0.22, 0.22]),
    }
    # Best other: 0.40 (occupancy), 0.25, 0.22, 0.22 (frontier); gaps 2, 8, -2, -12 pp.
    gap = worst_gap(means, "angle", 4)
    assert (gap["pp"], gap["panoramas"], gap["best_other"]) == (8.0, 2, "frontier")
    assert (gap["share"], gap["best_other_share"]) == (0.33, 0.25)
    first = worst_gap(means, "angle", 1)
    assert (first["pp"], first["panoramas"], first["best_other"]) == (2.0, 1, "occupancy")
    assert worst_gap({"angle": means["angle"]}, "angle", 4) is None


def test_the_real_report_has_the_curve_tables_and_figures(lab_benchmark):
    root, runs = lab_benchmark
    doc = write_benchmark_report(runs, root, {"command": "vantage benchmark --worlds lab"})
    (world,) = doc["curves"]
    assert set(world["planners"]) == {s["planner"] for s in runs}
    final = {s["planner"]: s["share_all_unseen_or_under"] for s in runs}
    for planner, info in world["planners"].items():
        assert info["by_panoramas"]["mean"][int(info["finish_panoramas"]["max"])] == final[planner]
        assert info["by_time"]["mean"][-1] == final[planner]
    at_full = world["at_panoramas"][-1]
    assert at_full["panoramas"] == next(s["panoramas"] for s in runs if s["planner"] == "frontier")
    assert at_full["shares"]["frontier"]["mean"] == final["frontier"]
    md = (root / "report.md").read_text()
    assert "### lab, 1 robot(s)" in section(md, "## Quality curves")
    (time_check,) = world["curve_targets"]
    seeds = f"met in {time_check['seeds_met']} of 1."
    assert f"Seed by seed (its frontier run's final share by that run's finish): {seeds}" in md
    for name in ("lab-1r_curves_panoramas.png", "lab-1r_curves_time.png"):
        assert (root / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_curve_targets_time_to_frontiers_share_and_the_hallway_at_16():
    """Hand-made hallway curves: angle reaches frontier's final 0.3 at 120 s, frontier ends
    at 200 s; angle's seen share by its 16th panorama is 0.05."""
    from server.evaluation.curves import curve_targets

    doc = {
        "angle": {
            "by_time": {"t_s": [0, 60, 120, 180], "mean": [1.0, 0.5, 0.3, 0.1]},
            "by_panoramas": {"seen_mean": [None] + [0.2] * 10 + [0.05] * 10},
        },
        "frontier": {
            "by_time": {"t_s": [0, 100, 200], "mean": [1.0, 0.6, 0.3]},
            "finish_s": {"mean": 200.0},
        },
    }
    time_check, hallway = curve_targets("hallway", doc)
    assert (time_check["value"], time_check["bound"], time_check["met"]) == (120, 200.0, True)
    assert hallway["value"] == 0.05 and hallway["met"]
    assert time_check["frontier_reached"] == 200 and "seeds_met" not in time_check
    doc["angle"]["by_time"]["mean"] = [1.0, 0.9, 0.8, 0.4]
    assert not curve_targets("office", doc)[0]["met"]  # never reaches 0.3
    assert len(curve_targets("office", doc)) == 1


def test_the_time_target_seed_by_seed_compares_each_seeds_runs():
    """Seed 0: angle reaches frontier's final 0.2 after its 2nd capture, at 90 s, before
    frontier's 100 s finish. Seed 1: at 150 s, after frontier's 120 s. Seed 2 has no
    frontier run. Frontier's mean curve reaches its mean final share (0.25) only at 120 s,
    its last seed's finish, after its mean finish (110 s)."""
    from server.evaluation.curves import curve_targets, quality_curves, reached_at

    def run(planner, seed, curve, times):
        return summary(
            planner=planner, seed=seed, panoramas=len(times), share=curve[-1],
            curve_all=curve, curve_seen=curve, curve_t=times, curve_end_s=times[-1],
        )  # fmt: skip

    angle = [
        run("angle", 0, [1.0, 0.5, 0.2, 0.1], [40, 90, 130]),
        run("angle", 1, [1.0, 0.6, 0.35, 0.3], [50, 100, 150]),
        run("angle", 2, [1.0, 0.1], [40]),
    ]
    frontier = [
        run("frontier", 0, [1.0, 0.4, 0.2], [50, 100]),
        run("frontier", 1, [1.0, 0.5, 0.3], [60, 120]),
    ]
    assert reached_at(angle[0], 0.2) == 90 and reached_at(angle[1], 0.2) is None
    assert reached_at(angle[2], 1.0) == 0.0
    (world,) = quality_curves(angle + frontier)
    (check,) = world["curve_targets"]
    assert (check["seeds_met"], check["seeds_compared"]) == (1, 2)
    assert check["share"] == 0.25 and check["bound"] == 110.0
    assert check["frontier_reached"] == 120.0
    runs = {"angle": angle, "frontier": frontier}
    assert curve_targets("w", world["planners"], runs)[0]["seeds_met"] == 1


def test_the_generated_plans_are_summarised_as_one_set(tmp_path):
    runs = [
        summary(world=w, planner=p, share=v, panoramas=n)
        for w, shares in (("office-1", (0.05, 0.10)), ("hall-2", (0.15, 0.30)))
        for p, v, n in zip(("angle", "frontier"), shares, (20, 10), strict=True)
    ]
    runs.append(summary(world="hallway", planner="angle", share=0.9))
    doc = write_benchmark_report(runs, tmp_path, {"command": "x"})
    generated = doc["generated_set"]
    assert generated["plans"] == ["hall-2", "office-1"]
    assert generated["planners"]["angle"]["share_seen"]["mean"] == pytest.approx(0.10)
    assert generated["planners"]["frontier"]["panoramas"]["mean"] == 10
    assert generated["targets_met"]["angle <= 0.7 x frontier"] == [2, 2]
    assert generated["targets_met"]["angle panoramas <= 2 x frontier's"] == [2, 2]
    assert (
        "## The generated set: 2 plans (hall-2, office-1)" in (tmp_path / "report.md").read_text()
    )


def test_the_ablation_pairs_angle_and_occupancy_seed_by_seed():
    from server.evaluation.curves import ablation

    def run(seed, curve):
        return {"seed": seed, "curve_all": curve, "panoramas": len(curve) - 1}

    runs = {
        "angle": [run(0, [1.0, 0.5, 0.2]), run(1, [1.0, 0.6, 0.3, 0.1])],
        "occupancy": [run(0, [1.0, 0.4, 0.3]), run(1, [1.0, 0.6, 0.4])],
    }
    rows = ablation(runs, [{"panoramas": 1}, {"panoramas": 2}], 3)
    assert [r["panoramas"] for r in rows] == [1, 2, 3]
    first, second, end = (r["angle_minus_occupancy"] for r in rows)
    assert first["mean"] == pytest.approx(0.05) and first["n"] == 2  # +0.1 and 0.0
    assert second["mean"] == pytest.approx(-0.1)  # -0.1 and -0.1
    assert end["mean"] == pytest.approx(-0.2)  # finished ones keep 0.2 vs 0.3, 0.1 vs 0.4
    assert ablation({"angle": runs["angle"]}, [], 3) is None


PARENT_SCRIPT = """
import time
from server.evaluation.benchmark import ProcessRuns
runs = ProcessRuns(1)
runs.pool.submit(time.sleep, 120)
while not runs.pool._processes:
    time.sleep(0.05)
print(next(iter(runs.pool._processes)), flush=True)
time.sleep(120)
"""


def _alive(pid: int) -> bool:
    """Whether the process runs (a zombie nobody has reaped yet has ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state != "Z"


def test_a_killed_benchmarks_workers_end_with_it():
    """SIGKILL runs no clean-up in the benchmark: its pool worker, busy with a run, notices
    that its parent is gone and ends instead of finishing the run for nobody."""
    with subprocess.Popen([sys.executable, "-c", PARENT_SCRIPT], stdout=subprocess.PIPE) as parent:
        try:
            worker = int(parent.stdout.readline())
            time.sleep(3)
            assert _alive(worker)  # while the benchmark is
            parent.kill()
            parent.wait(10)
            deadline = time.monotonic() + 30
            while _alive(worker) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert not _alive(worker)
        finally:
            parent.kill()
