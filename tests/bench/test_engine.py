"""`vantage bench incremental`: the cached step it times decides as a fresh planner does."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_incremental_step_keeps_the_rewards_and_the_goal_of_a_fresh_planner():
    """Both reward caches forget what the extra panorama changed (the exploring candidates
    read the collapsed view's): an earlier version invalidated only the layers' cache, and
    the step it timed chose another goal than a fresh planner."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "server.cli", "bench", "incremental", "--json"],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    assert doc["same_rewards"] and doc["same_goal"], doc
    assert doc["update_seconds"] <= doc["incremental_seconds"]  # the update is part of the step


def _reward(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    base = ["--map", "lse_arena", "--start", "1.78,1.03", "--known-radius", "1", "--json"]
    return subprocess.run(
        [sys.executable, "-m", "server.cli", "bench", "reward", *base, *args],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (("--beams", "0"), "argument --beams: must be >= 1, got 0"),
        (("--stride", "0"), "argument --stride: must be >= 1, got 0"),
        (("--stride", "-2"), "argument --stride: must be >= 1, got -2"),
        (("--stride", "two"), "argument --stride: expected a whole number, got 'two'"),
        (("--known-radius", "-1"), "argument --known-radius: must be a finite distance > 0"),
        (("--known-radius", "nan"), "argument --known-radius: must be a finite distance > 0"),
        (("--start", "100,100"), "--start 100,100 is outside the map lse_arena"),
        (("--known-radius", "0.01", "--stride", "7"), "no free cell on a stride of 7 lies within"),
    ],
)
def test_reward_refuses_arguments_it_cannot_time_in_one_line(args, says):
    """Each was a traceback, a warning and a count, or a silent `"poses": 0` before."""
    done = _reward(*args)
    assert done.returncode == 2, done.stderr
    assert done.stdout == "" and "Traceback" not in done.stderr
    assert says in done.stderr.strip().splitlines()[-1]


def test_reward_prints_the_spec_line_for_one_beam_and_every_cell():
    doc = json.loads(_reward("--beams", "1", "--stride", "1").stdout.strip().splitlines()[-1])
    assert set(doc) == {"poses", "beams_per_pose", "seconds", "beams_per_second", "threads"}
    assert doc["beams_per_pose"] == 1 and doc["poses"] > 0
