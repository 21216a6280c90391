"""A full mission of a ROS 2 robot: a real server, `vantage robot --ros2` and the Nav2 stand-in.

Everything is real but Nav2 itself: the server (uvicorn, SQLite), the adapter as its own
process (the CLI), Zenoh sessions over loopback, CDR payloads. The mission takes panoramas
at goals the stand-in reaches, gets one goal aborted and re-planned, survives the Zenoh link
being cut and restored, and ends with an operator's stop that cancels the running Nav2 goal.
The figures (latency, stop to cancel) are printed for docs/real-robots.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import re
import subprocess
import sys
import time

import httpx
import websockets
from live_server import REPO, free_port, wait_status

from server.worlds.world import load_world

CONFIG = """\
camera:
  frames: 8
retry:
  initial_s: 0.1
  max_s: 0.5
"""


def wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = predicate()
        if got:
            return got
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def events_of(mission_url: str, kind: str) -> list[dict]:
    """The mission's stored events of one kind, read from the operator stream."""

    async def read() -> list[dict]:
        got = []
        async with websockets.connect(mission_url) as ws:
            while True:
                try:
                    event = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
                except TimeoutError:
                    return got
                if event.get("type") == kind:
                    got.append(event)

    return asyncio.run(read())


def test_ros2_robot_mission_through_zenoh(tmp_path, standin, vantage_server):
    server = vantage_server
    port = free_port()
    # small_house, not the lab: one robot explores the lab in about 4 panoramas, and this
    # mission needs a goal after the abort, the cut and its panorama to stop.
    house = load_world("small_house")
    s = standin(world=house, port=port, speed_mps=0.8)
    s.abort_goals = {2}
    (tmp_path / "robot.yaml").write_text(CONFIG)
    adapter = None
    stack = contextlib.ExitStack()
    try:
        client = stack.enter_context(httpx.Client(base_url=server.url, timeout=60))
        start = list(house.starts[0])
        body = {
            "name": "ros2",
            "world": "small_house",
            "planner": "angle",
            "robots": [{"name": "tb4", "kind": "remote", "start": start}],
            "panorama_width": 128,
            "max_panoramas": 12,
        }
        created = client.post("/api/missions", json=body).json()
        mission_id, token = created["id"], created["robots"][0]["token"]
        cmd = [
            sys.executable,
            "-m",
            "server.cli",
            "robot",
            "--ros2",
            f"tcp/127.0.0.1:{port}",
            "--ros2-config",
            str(tmp_path / "robot.yaml"),
            "--server",
            f"{server.ws_url}/api/robots/connect",
            "--panorama-width",
            "128",
        ]
        env = {**server.env, "VANTAGE_ROBOT_TOKEN": token}
        adapter = subprocess.Popen(
            cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        assert client.post(f"/api/missions/{mission_id}/start").status_code == 200

        def panoramas() -> int:
            return len(client.get(f"/api/missions/{mission_id}/panoramas").json())

        def nav_events(what):
            return [e for e in s.events if e[1] == what]

        # Goal 2 is aborted at once.
        wait_for(lambda: len(nav_events("navigate")) >= 3, 90, "the goal after the abort")
        results = nav_events("navigate_result")
        aborted = next(e for e in results if e[2] == "aborted")
        failed_xy = [float(v) for v in nav_events("navigate")[1][2].split(",")]
        next_xy = [float(v) for v in nav_events("navigate")[2][2].split(",")]
        replan_s = nav_events("navigate")[2][0] - aborted[0]
        # The next goal is planned away from it (excluded for a while), unless nothing else is
        # left: then the decision says it tries the goal again (the stand-in aborts goal 2 only).
        replanned = client.get(f"/api/missions/{mission_id}/decisions").json()[2]
        assert math.dist(failed_xy, next_xy) > 0.9 or replanned["retry"], replanned
        succeeded = next(e for e in results if e[2] == "succeeded")
        first_spin = next(e for e in s.events if e[1] == "spin" and e[0] > succeeded[0])
        result_to_spin_s = first_spin[0] - succeeded[0]

        # The link is cut while a goal runs, and restored: the mission carries on.
        wait_for(lambda: panoramas() >= 3, 40, "three panoramas")
        before = len(nav_events("navigate"))
        wait_for(lambda: len(nav_events("navigate")) > before, 40, "a goal to cut")
        s.cut()
        time.sleep(1.5)
        s.restore()
        after_cut = panoramas()
        wait_for(lambda: panoramas() > after_cut, 40, "a panorama after the cut")

        # An operator's stop while Nav2 drives cancels the Nav2 goal.
        before = len(nav_events("navigate"))
        wait_for(lambda: len(nav_events("navigate")) > before, 40, "a goal to stop")
        time.sleep(0.2)
        t_stop = time.monotonic()
        assert client.post(f"/api/missions/{mission_id}/stop").status_code == 200
        cancel = wait_for(lambda: [e for e in s.events if e[1] == "cancel"], 5, "the cancel")
        stop_to_cancel_s = cancel[0][0] - t_stop
        mission = wait_status(client, mission_id, ("stopped",), 20)
        out, err = adapter.communicate(timeout=20)

        # The re-plan's own time is the planner's; the rest is the adapter, the link and the
        # server's bookkeeping (the goal_failed event and the decision written to SQLite).
        decisions = client.get(f"/api/missions/{mission_id}/decisions").json()
        planner_ms = decisions[2]["seconds"]["total"] * 1000
        sent_ms = [float(m) for m in re.findall(r"sent ([0-9.]+) ms after the server's goal", err)]
        print(
            f"\nros2 figures: abort -> next NavigateToPose {replan_s * 1000:.1f} ms "
            f"(planner {planner_ms:.1f} ms); adapter, server goal -> NavigateToPose: "
            f"max {max(sent_ms):.2f} ms of {len(sent_ms)}; result -> first Spin "
            f"{result_to_spin_s * 1000:.1f} ms (camera period {1000 / s.camera_hz:.0f} ms); "
            f"stop -> Nav2 cancel {stop_to_cancel_s * 1000:.1f} ms"
        )
        assert stop_to_cancel_s < 1.0
        assert len(sent_ms) >= 4 and max(sent_ms) <= 50
        assert replan_s * 1000 - planner_ms <= 250  # loaded CI machines: SQLite commits vary
        # Between a result and the first Spin the adapter waits for one fresh camera frame.
        assert result_to_spin_s <= 1 / s.camera_hz + 0.05
        assert adapter.returncode == 0 and "stopped: operator stop" in out
        assert "Traceback" not in err, err[-3000:]
        assert "lost the Zenoh router" in err and "is back" in err
        assert "goal 2 failed: Nav2 aborted the goal" in err or "failed: Nav2 aborted" in err
        stored = client.get(f"/api/missions/{mission_id}/panoramas").json()
        assert len(stored) == mission["panorama_count"] >= 4
        png = client.get(f"/api/panoramas/{stored[-1]['id']}/color.png")
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        events_url = f"{server.ws_url}/api/missions/{mission_id}/events"
        failed = events_of(events_url, "goal_failed")
        assert len(failed) == 1 and "aborted" in failed[0]["data"]["reason"]
    finally:
        if adapter is not None and adapter.returncode is None:
            adapter.kill()
            print("adapter's log:", adapter.communicate()[1][-4000:])
            print("stand-in's events:", [(e[1], e[2]) for e in s.events])
            print("missions:", httpx.get(f"{server.url}/api/missions", timeout=30).text[:3000])
            decisions = httpx.get(f"{server.url}/api/missions/{mission_id}/decisions", timeout=30)
            print("decisions:", decisions.text[:4000])
        stack.close()
