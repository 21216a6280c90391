"""examples/08_read_beside.py: one folder's angle runs beside another's baselines, on a real
`vantage benchmark --quick` folder and a copy of it whose frontier run was altered."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
SCRIPT = ROOT / "examples" / "08_read_beside.py"


@pytest.fixture(scope="module")
def script(example):
    return example(SCRIPT.name)


def test_a_folder_beside_itself_reads_as_its_report(script, quick_benchmark):
    report = json.loads((quick_benchmark / "report.json").read_text())
    (curves,) = report["curves"]  # the hallway
    (line,) = script.read_beside(quick_benchmark, quick_benchmark)
    assert line["world"] == curves["world"] == "hallway"
    assert line["gap_pp"] == curves["gap_target"]["pp"]
    assert line["gap_met"] == curves["gap_target"]["met"]
    assert line["time_met"] == curves["curve_targets"][0]["met"]
    assert line["seeds_compared"] == 1
    summary = script.summary_line([line])
    assert summary["plans"] == 1 and summary["time_met"] == int(line["time_met"])


def test_the_baselines_come_from_the_other_folder_only(script, quick_benchmark, tmp_path):
    """In a copy whose frontier run ends with every segment well imaged (a share of 0), the
    angle run cannot reach frontier's final share: read beside the copy's baselines the
    time target fails, while the copy's angle runs beside the original's read as before."""
    altered = tmp_path / "altered"
    shutil.copytree(quick_benchmark, altered)
    (frontier,) = altered.glob("runs/*/frontier/seed0/summary.json")
    summary = json.loads(frontier.read_text())
    summary["curve_all"] = [*summary["curve_all"][:-1], 0.0]
    frontier.write_text(json.dumps(summary))
    (original,) = script.read_beside(quick_benchmark, quick_benchmark)
    (against_altered,) = script.read_beside(quick_benchmark, altered)
    assert against_altered["time_met"] is False and against_altered["seeds_met"] == 0
    assert script.read_beside(altered, quick_benchmark) == [original]


def test_the_script_prints_its_lines_and_names_folders_without_runs(quick_benchmark, tmp_path):
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--angle", str(quick_benchmark), "--baselines",
         str(quick_benchmark)],
        check=True, cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    *worlds, summary = [json.loads(line) for line in out.stdout.splitlines()]
    assert [w["world"] for w in worlds] == ["hallway"] and summary["plans"] == 1
    empty = subprocess.run(
        [sys.executable, str(SCRIPT), "--angle", str(quick_benchmark), "--baselines",
         str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    assert empty.returncode == 2
    assert "no world has angle runs" in empty.stderr and "Traceback" not in empty.stderr
