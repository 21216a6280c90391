"""`vantage evaluate` end to end on a real `vantage explore` run, its bad inputs, and its speed."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from server.evaluation.metric import segment_pixels, wall_segments
from server.evaluation.report import evaluate_captures
from server.evaluation.visibility import reachable_free
from server.worlds.shipped import MAPS_DIR
from server.worlds.world import load_world

VANTAGE = Path(sys.executable).with_name("vantage")
SHARED_MAPS = MAPS_DIR
REPORT_KEYS = {
    "world",
    "planner",
    "panoramas",
    "area_covered_m2",
    "segments",
    "segments_seen",
    "share_seen_under_threshold",
    "share_all_unseen_or_under",
    "histogram_counts",
    "histogram_edges_px",
    "efficiency",
}


def vantage(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(VANTAGE), *args], capture_output=True, text=True, timeout=300, check=False
    )


@pytest.fixture(scope="module")
def lab_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lab")
    done = vantage(
        "explore", "--world", "lab", "--no-images", "--max-panoramas", "3", "--out", str(out)
    )
    assert done.returncode == 0, done.stderr
    return out


def test_evaluate_writes_the_report_and_figures(lab_run: Path):
    done = vantage("evaluate", "--world", "lab", "--captures", str(lab_run / "captures.json"))
    assert done.returncode == 0, done.stderr
    assert "3 panoramas" in done.stdout and len(done.stdout.strip().splitlines()) == 1
    report = json.loads((lab_run / "report.json").read_text())
    assert report.keys() >= REPORT_KEYS
    assert report["panoramas"] == 3 and report["world"] == "lab"
    assert 0 < report["segments_seen"] <= report["segments"]
    assert 0 < report["area_covered_m2"] <= report["reachable_free_m2"]
    for name, min_side in (("histogram.png", 200), ("map.png", 300)):
        with Image.open(lab_run / name) as image:
            image.load()
            assert image.mode == "RGB"
            assert min_side <= min(image.size) and max(image.size) <= 3000


def test_evaluate_json_out_dir_and_options(lab_run: Path, tmp_path: Path):
    captures = str(lab_run / "captures.json")
    done = vantage(
        "evaluate", "--world", "lab", "--captures", captures, "--out", str(tmp_path),
        "--max-range", "2", "--threshold", "30", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    printed = json.loads(done.stdout.strip().splitlines()[-1])
    assert printed == json.loads((tmp_path / "report.json").read_text())
    assert printed["max_range_m"] == 2 and printed["threshold_px"] == 30
    assert {p.name for p in tmp_path.iterdir()} == {"report.json", "histogram.png", "map.png"}


def test_figures_are_deterministic(lab_run: Path, tmp_path: Path):
    captures = str(lab_run / "captures.json")
    for k in (1, 2):
        out = str(tmp_path / str(k))
        done = vantage("evaluate", "--world", "lab", "--captures", captures, "--out", out)
        assert done.returncode == 0, done.stderr
    for name in ("report.json", "histogram.png", "map.png"):
        assert (tmp_path / "1" / name).read_bytes() == (tmp_path / "2" / name).read_bytes()


@pytest.mark.parametrize(
    "content, world, message",
    [
        (None, "lab", "cannot read"),
        ("{not json", "lab", "not valid JSON"),
        ('{"captures": [{"x": 1.0}]}', "lab", "capture 0 has no 'y'"),
        ('{"captures": [{"x": "a", "y": 1}]}', "lab", "capture 0 'x' must be a finite number"),
        ('{"captures": [{"x": 1, "y": 1}, {"x": 999, "y": 0}]}', "lab", "capture 1"),
        ('{"captures": [{"x": 1e308, "y": 0}]}', "lab", "capture 0 at (1e+308, 0.0) is outside"),
        ('{"world": "lab"}', "lab", "no 'captures' list"),
        ("[1, 2]", "lab", "JSON object"),
        ('{"captures": []}', "no-such-world", "no-such-world"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path: Path, content, world, message):
    path = tmp_path / "captures.json"
    if content is not None:
        path.write_text(content)
    done = vantage("evaluate", "--world", world, "--captures", str(path))
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr


def test_evaluate_captures_reports_the_paper_on_hallway():
    world = load_world("hallway")
    x, y = world.starts[0]
    report = evaluate_captures(world, {"planner": "angle", "captures": [{"x": x, "y": y}]})
    assert report["paper"]["angle"]["share_seen_under_threshold"] == 0.114
    assert report["panoramas"] == 1 and report["segments_seen"] > 0


def test_metric_speed_on_willow_with_150_captures():
    """Informative only (the target is <= 10 s): printed, not asserted."""
    world = load_world(SHARED_MAPS / "willow.yaml")
    reachable = reachable_free(world.solid, world.geometry, world.starts[0])
    cells = np.argwhere(reachable)
    rng = np.random.default_rng(0)
    rows, cols = cells[rng.choice(len(cells), size=150, replace=False)].T
    xy = np.stack(world.geometry.world_from_cell(rows, cols), axis=1)
    warm = wall_segments(world.solid, world.geometry, reachable)
    segment_pixels(world.solid, world.geometry, warm, xy[:2])  # numba compile/cache load
    t0 = time.perf_counter()
    segments = wall_segments(world.solid, world.geometry, reachable)
    pixels = segment_pixels(world.solid, world.geometry, segments, xy)
    seconds = time.perf_counter() - t0
    t1 = time.perf_counter()
    evaluate_captures(world, {"captures": [{"x": float(a), "y": float(b)} for a, b in xy]})
    full = time.perf_counter() - t1
    print(
        f"\nwillow metric: {len(segments)} segments x 150 captures in {seconds:.2f} s"
        f" (full report incl. coverage {full:.2f} s); {int((pixels > 0).sum())} seen"
    )


def test_a_runs_quality_curve_ends_at_its_reports_shares_and_steps_through_its_prefixes(
    lab_run: Path,
):
    """Entry k of the benchmark's curve is the report of the first k captures in time order;
    the last is the report of the whole run."""
    from server.evaluation.report import curve_fields

    world = load_world("lab")
    doc = json.loads((lab_run / "captures.json").read_text())
    metrics = json.loads((lab_run / "metrics.json").read_text())
    fields = curve_fields(world, doc, metrics["sim_seconds"])
    ordered = sorted(doc["captures"], key=lambda c: c["t"])
    assert fields["curve_t"] == [c["t"] for c in ordered] and len(ordered) == 3
    for k in range(1, len(ordered) + 1):
        report = evaluate_captures(world, {**doc, "captures": ordered[:k]})
        assert fields["curve_all"][k] == report["share_all_unseen_or_under"]
        assert fields["curve_seen"][k] == report["share_seen_under_threshold"]
    assert fields["curve_all"][0] == 1.0 and fields["curve_seen"][0] is None
    assert fields["curve_end_s"] == pytest.approx(max(metrics["sim_seconds"], ordered[-1]["t"]))


@pytest.mark.parametrize(
    "captures, note",
    [
        ([], "the captures list is empty, so every wall segment is unseen"),
        (
            [{"x": -2.0, "y": 0.0}, {"x": 0.6, "y": -0.4}],  # the second inside the lab's table
            "1 capture(s) lie inside a wall or obstacle of 'lab' and see nothing (the first: "
            "capture 1 at (0.6, -0.4))",
        ),
    ],
)
def test_captures_that_can_see_nothing_are_scored_with_a_note(tmp_path: Path, captures, note):
    path = tmp_path / "captures.json"
    path.write_text(json.dumps({"captures": captures}))
    done = vantage("evaluate", "--world", "lab", "--captures", str(path))
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() == f"vantage: note: {note}"
