"""`vantage bench load` on a small scale: several missions of simulated robots at once on
PostgreSQL all complete, and every figure of the report is measured (not the timings'
targets: docs/benchmarks.md has those, from the full 10 x 3 run)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from server.bench.load import LoadOptions, demote_robots, run_load


def test_three_missions_of_two_robots_on_postgresql(postgres):
    options = LoadOptions(
        missions=3, robots=2, world="lab", max_panoramas=2, panorama_width=128,
        clients=2, timeout_s=600, database=postgres.new_database("load"),
    )  # fmt: skip
    # The robots run at idle priority (demote_robots), so while the suite's other workers
    # keep both cores busy they wait: 38 s on two workers, 170 s on three.
    result = run_load(options)
    assert result["completed"] == 3 and result["statuses"] == ["completed"], result
    assert result["panoramas"] == 3 * 2
    # Each mission's stream saw at least its status change and both panoramas live.
    assert result["events"] >= 3 * 3
    assert result["requests"] > 0 and 0 < result["api_p50_ms"] <= result["api_p95_ms"]
    assert 0 <= result["event_p50_ms"] <= result["event_p95_ms"] <= result["event_max_ms"]
    assert result["server_rss_peak_mb"] > 50 and result["robots_rss_peak_mb"] > 50


def test_bad_counts_are_one_line(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "server.cli", "bench", "load", "--missions", "0"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "vantage: error: --missions and --robots take positive whole numbers"
    ]


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="SCHED_IDLE is Linux's")
def test_robot_processes_are_demoted_to_the_lowest_priority():
    """Every thread of a robot process gets SCHED_IDLE and nice 19, once; a process that is
    already gone is skipped."""
    code = "import threading, time; threading.Thread(target=time.sleep, args=(30,)).start()"
    robot = subprocess.Popen([sys.executable, "-c", f"{code}; time.sleep(30)"])
    try:
        deadline = 50
        while len(os.listdir(f"/proc/{robot.pid}/task")) < 2 and deadline:
            deadline -= 1
            time.sleep(0.1)
        threads = [int(t) for t in os.listdir(f"/proc/{robot.pid}/task")]
        assert len(threads) == 2
        demoted: set[int] = set()
        demote_robots([robot.pid, 2**22 + 1], demoted)  # above Linux's largest pid
        assert demoted == set(threads)
        for tid in threads:
            assert os.sched_getscheduler(tid) == os.SCHED_IDLE
            assert os.getpriority(os.PRIO_PROCESS, tid) == 19
    finally:
        robot.kill()
        robot.wait()
