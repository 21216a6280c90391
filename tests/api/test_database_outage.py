"""PostgreSQL gone for a few seconds under a running mission: the robot whose panorama could
not be stored is told to come back (1012), sends it again, and the mission goes on to its
end with every panorama; before, the mission hung at running with no robot left."""

from __future__ import annotations

import os
import time

import httpx
import pytest
from live_server import ServerProcess

from server.bench.postgres import LocalPostgres, PostgresUnavailableError


@pytest.fixture
def own_postgres():
    """A cluster of this test's own, which it stops and starts: the session's is shared. In
    CI a missing server fails the test, as the session fixture's does; elsewhere it skips."""
    try:
        cluster = LocalPostgres().start()
    except (PostgresUnavailableError, OSError) as exc:
        if os.environ.get("CI") == "true":
            pytest.fail(f"PostgreSQL is required in CI and did not start: {exc}")
        pytest.skip(f"no PostgreSQL server here ({exc})")
    yield cluster
    cluster.stop()


def test_a_mission_outlives_a_short_database_outage(tmp_path, own_postgres):
    pg = own_postgres
    url = pg.new_database()
    env = {"VANTAGE_SIM_TIME_SCALE": "0.5"}  # about a panorama a second
    server = ServerProcess(tmp_path / "data", env, database_url=url).start()
    try:
        with httpx.Client(base_url=server.url, timeout=40) as client:
            body = {"name": "outage", "world": "hallway", "planner": "angle"}
            body |= {"robots": [{"name": "a"}], "panorama_width": 128, "max_panoramas": 10}
            mid = client.post("/api/missions", json=body).json()["id"]
            client.post(f"/api/missions/{mid}/start").raise_for_status()
            mission = lambda: client.get(f"/api/missions/{mid}").json()  # noqa: E731
            deadline = time.monotonic() + 90
            while mission()["panorama_count"] < 3:
                assert time.monotonic() < deadline, "no third panorama"
                time.sleep(0.2)
            pg.halt()
            time.sleep(6)  # the robot's next panorama comes while it is down
            pg.start_again()
            deadline = time.monotonic() + 120
            while (done := mission())["status"] == "running":
                assert time.monotonic() < deadline, f"still running: {done}"
                time.sleep(0.5)
            assert (done["status"], done["termination"]) == (
                "completed",
                "panorama budget reached",
            )
            indices = sorted(
                p["index"] for p in client.get(f"/api/missions/{mid}/panoramas").json()
            )
            assert indices == list(range(10))
    finally:
        server.stop()
    assert "Traceback" not in server.log.read_text()
