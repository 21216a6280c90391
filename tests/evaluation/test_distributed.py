"""`vantage benchmark --ray`: the quick benchmark on a local Ray cluster reports the same
numbers as the process pool; run folders travel to and from the tasks; a finished run is
reused without a task; a cluster that cannot be joined is one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from server.evaluation.distributed import (
    RayRuns,
    pack,
    run_task,
    task_inputs,
    unpack,
    world_files,
)
from server.evaluation.runs import RunSpec, WorldSpec, run_one, seeded_starts
from server.worlds.generate import generate_plan, write_plan
from server.worlds.world import load_world

VANTAGE = Path(sys.executable).with_name("vantage")
TIMING = ("command", "jobs", "runner", "finished_utc", "cpu_count")
"""Report fields that say how and when it ran, not what it found."""


def numbers(doc):
    """The report without its timings: every *wall* field (run and benchmark wall seconds)
    and the fields of TIMING."""
    if isinstance(doc, dict):
        return {k: numbers(v) for k, v in doc.items() if "wall" not in k and k not in TIMING}
    if isinstance(doc, list):
        return [numbers(v) for v in doc]
    return doc


def benchmark(out: Path, *extra: str) -> dict:
    # --max-panoramas 6 keeps the pair of runs near a minute on two busy cores; every other
    # setting is --quick's (hallway, one seed, the four planners, augmented after angle).
    done = subprocess.run(
        [str(VANTAGE), "benchmark", "--quick", "--max-panoramas", "6", "--jobs", "2",
         "--quiet", "--out", str(out), *extra],
        capture_output=True, text=True, timeout=240, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "4 runs (0 failed)" in done.stdout
    return json.loads((out / "report.json").read_text())


def test_quick_on_a_local_ray_cluster_equals_the_process_pool(tmp_path):
    pool = benchmark(tmp_path / "pool")
    ray = benchmark(tmp_path / "ray", "--ray")
    assert pool["runner"] == "processes" and ray["runner"] == "ray local"
    assert numbers(ray) == numbers(pool)
    assert {s["planner"] for s in ray["runs"]} == {
        "angle", "occupancy", "frontier", "augmented-frontier",
    }  # fmt: skip
    # The folders came back to this machine, file for file; augmented replayed the drive
    # the frontier task sent back.
    for root in ("pool", "ray"):
        runs = tmp_path / root / "runs"
        assert (runs / "hallway-1r/frontier/seed0/drive.json").is_file()
    names = sorted(p.relative_to(tmp_path / "pool") for p in (tmp_path / "pool/runs").rglob("*"))
    assert names == sorted(
        p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray/runs").rglob("*")
    )
    metrics = tmp_path / "ray/runs/hallway-1r/augmented-frontier/seed0/metrics.json"
    assert json.loads(metrics.read_text())["frontier_drive_reused"] is True


def test_a_task_runs_a_yaml_world_that_is_not_on_its_machine(tmp_path):
    """The worker's side without Ray: the world's files and the run folder travel as bytes;
    the summary names the world by the caller's path, so the caller can reuse it later."""
    plan = write_plan(generate_plan(3), tmp_path / "caller")
    world = WorldSpec(str(plan), plan.stem, 1, 2)
    spec = RunSpec(world, "frontier", 0, seeded_starts(load_world(plan), 1, 0))
    files = world_files(str(plan))
    assert set(files) == {plan.name, plan.with_suffix(".pgm").name}
    for path in list(plan.parent.iterdir()):
        path.unlink()  # the "worker" has no such file
    root = tmp_path / "out"
    summary, folder = run_task(spec, task_inputs(spec, root), files, 1)
    assert "error" not in summary and summary["settings"]["world"] == str(plan)
    assert summary["panoramas"] == 2 and {"summary.json", "drive.json"} <= set(folder)
    unpack(folder, spec.folder(root))
    assert pack(spec.folder(root)) == folder
    # Back on the caller: the finished folder is reused, without a cluster or a task.
    runs = RayRuns(None, 1)
    reused = runs.submit(spec, root).result(timeout=0)
    assert reused["reused"] is True and reused["panoramas"] == 2
    write_plan(generate_plan(3), tmp_path / "caller")
    assert run_one(spec, root)["reused"] is True


def test_unpack_refuses_paths_outside_the_run_folder(tmp_path):
    with pytest.raises(ValueError, match="outside its folder"):
        unpack({"../../evil.json": b"{}"}, tmp_path / "run")
    assert not (tmp_path.parent / "evil.json").exists()


def test_a_cluster_that_cannot_be_joined_is_one_line(tmp_path):
    done = subprocess.run(
        [str(VANTAGE), "benchmark", "--quick", "--ray", "127.0.0.1:1", "--quiet",
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr[-2000:]
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("vantage: error: cannot join the Ray cluster at 127.0.0.1:1"), last
    assert "Traceback" not in done.stderr
