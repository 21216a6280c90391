"""`vantage bench incremental`: the cached step it times decides as a fresh planner does."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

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
