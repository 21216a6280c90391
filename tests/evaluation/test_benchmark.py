"""`vantage benchmark`: seeds, aggregation over seeds, the matched augmented count, the
report's tables, a real tiny run, and one-line CLI errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from server.evaluation.aggregate import (
    PLANNER_LABEL,
    aggregate,
    matched_counts,
    spread,
    targets,
)
from server.evaluation.benchmark import first_runs, follow_up, run_benchmark
from server.evaluation.benchmark_report import write_benchmark_report
from server.evaluation.runs import (
    NOT_RUN,
    START_JITTER_M,
    RunSpec,
    WorldSpec,
    run_one,
    seeded_starts,
)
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
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, names):
    done = vantage("benchmark", *args, "--out", str(tmp_path / "out"), timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vantage: error:") and names in lines[0]
    assert not (tmp_path / "out").exists()


def test_quick_is_hallway_one_seed_with_a_panorama_budget(tmp_path):
    done = vantage("benchmark", "--quick", "--report-only", "--quiet", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert [(w["label"], w["robots"], w["max_panoramas"]) for w in report["worlds"]] == [
        ("hallway", 1, 24)
    ]
    assert report["seeds"] == 1 and len(report["runs"]) == 4
    assert all(s["error"] == NOT_RUN for s in report["runs"])
