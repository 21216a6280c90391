"""`vantage bench team`: the sweep's figures, its resumable run files and its report."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from PIL import Image

from server.bench.team import with_speedups
from server.evaluation.figures import speedup_png

ROOT = Path(__file__).resolve().parents[2]


def vantage(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "server.cli", *args], capture_output=True, text=True, env=env
    )


def test_a_lab_sweep_reports_every_figure_and_reuses_its_runs(tmp_path):
    args = ("bench", "team", "--world", "lab", "--sizes", "1,2", "--out", str(tmp_path), "--json")
    done = vantage(*args)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    one, two = doc["runs"]
    assert (one["robots"], two["robots"]) == (1, 2)
    assert one["speedup"] == 1.0 and two["speedup"] == round(
        one["sim_seconds"] / two["sim_seconds"], 2
    )
    assert one["bytes_shared"] == 0 < two["bytes_shared"]  # a lone robot shares nothing
    for run in (one, two):
        assert run["panoramas"] >= 2 and run["sim_seconds"] > 0 and run["wall_seconds"] > 0
        assert 0 <= run["idle_seconds_per_robot"] <= run["sim_seconds"]
        assert 0 < run["coverage_line_of_sight"] <= 1 and 0 <= run["blind_spot_share"] <= 1
        assert run["decision_p95_seconds"] > 0
    assert one["idle_seconds_per_robot"] == 0.0  # alone, it never waits for a teammate
    table = (tmp_path / "team.md").read_text()
    assert "| 2 | greedy |" in table and "speedup.png" in table
    with Image.open(tmp_path / "speedup.png") as image:
        assert image.size == (560, 420)
    # A second call reuses the kept runs: the same figures, wall times included.
    again = vantage(*args)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout.strip().splitlines()[-1]) == doc


def test_bad_sizes_and_assignments_are_named():
    for flag, value, message in (
        ("--sizes", "0,2", "team sizes must be >= 1"),
        ("--sizes", "one", "expected team sizes like 1,2,5"),
        ("--assignments", "greedy,lottery", "unknown assignment 'lottery'"),
    ):
        done = vantage("bench", "team", "--world", "lab", flag, value)
        assert done.returncode == 2 and message in done.stderr, done.stderr
        assert "Traceback" not in done.stderr


def test_speedups_are_against_the_smallest_team_of_the_same_assignment():
    rows = [
        {"assignment": "greedy", "robots": 1, "sim_seconds": 1000.0},
        {"assignment": "greedy", "robots": 4, "sim_seconds": 250.0},
        {"assignment": "auction", "robots": 2, "sim_seconds": 600.0},
        {"assignment": "auction", "robots": 4, "sim_seconds": 200.0},
    ]
    assert [r["speedup"] for r in with_speedups(rows)] == [1.0, 4.0, 1.0, 3.0]
    png = speedup_png([("greedy", [(1, 1.0), (4, 4.0)])], title="t")
    assert png.startswith(b"\x89PNG")
