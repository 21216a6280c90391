"""A data folder belongs to one server: a second `vantage serve` on it is refused, and a
database or blob folder the server cannot write is refused at its start in one line, not
as a 500 at a mission's first write."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import httpx
import pytest

from server.storage.db import migrate
from tests.api.live_server import REPO, ServerProcess, free_port

UNPRIVILEGED = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search,-fowner"]
"""As root, file modes bind only once these capabilities are gone (CI runs as root)."""


def _serve(data_dir, timeout=60, database_url=None) -> subprocess.CompletedProcess:
    """`vantage serve` on data_dir (and database_url, or the folder's SQLite), expected to
    refuse and exit."""
    cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(free_port())]
    cmd += ["--viser-port", str(free_port()), "--data-dir", str(data_dir)]
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: file modes cannot bind")
        cmd = UNPRIVILEGED + cmd
    env = {k: v for k, v in os.environ.items() if k != "VANTAGE_DATABASE_URL"}
    if database_url is not None:
        env["VANTAGE_DATABASE_URL"] = database_url
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)


def _running_mission(client: httpx.Client) -> int:
    """A started mission whose remote robot never comes: it stays running."""
    body = {"name": "held", "world": "lab", "planner": "frontier"}
    body["robots"] = [{"name": "field", "kind": "remote"}]
    mid = client.post("/api/missions", json=body).json()["id"]
    client.post(f"/api/missions/{mid}/start").raise_for_status()
    return mid


def _assert_still_running(client: httpx.Client, mid: int) -> None:
    """The refused server did not mark the first's mission as interrupted."""
    mission = client.get(f"/api/missions/{mid}").json()
    assert (mission["status"], mission["status_reason"]) == ("running", None)


def test_a_second_server_on_the_same_data_folder_is_refused_and_leaves_the_first_alone(
    tmp_path,
):
    data = tmp_path / "data"
    first = ServerProcess(data).start()
    try:
        with httpx.Client(base_url=first.url, timeout=30) as client:
            mid = _running_mission(client)
            second = _serve(data)
            assert second.returncode == 2, second.stderr
            assert "Traceback" not in second.stderr
            assert (
                f"vantage: error: the data folder {data} is in use by another vantage serve "
                f"(pid {first.proc.pid})" in second.stderr
            )
            _assert_still_running(client, mid)
    finally:
        first.kill()
    # A killed server's lock goes with it: the folder is free again.
    again = ServerProcess(data).start()
    try:
        with httpx.Client(base_url=again.url, timeout=30) as client:
            assert client.get(f"/api/missions/{mid}").json()["status"] == "paused"
    finally:
        again.stop()


def test_a_second_server_on_the_same_postgresql_database_is_refused(tmp_path, postgres):
    """Each with its own data folder: the folder's lock cannot see it, the database's can.
    Without it the second took the first's running missions for interrupted ones."""
    url = postgres.new_database()
    first = ServerProcess(tmp_path / "first", database_url=url).start()
    try:
        with httpx.Client(base_url=first.url, timeout=30) as client:
            mid = _running_mission(client)
            second = _serve(tmp_path / "second", database_url=url)
            assert second.returncode == 2, second.stderr
            assert "Traceback" not in second.stderr and "secret" not in second.stderr
            assert "is in use by another vantage serve; stop it, or give this one a" in (
                second.stderr
            )
            _assert_still_running(client, mid)
    finally:
        first.kill()
    again = ServerProcess(tmp_path / "second", database_url=url).start()  # the lock went
    again.stop()


def test_a_database_file_the_server_cannot_write_is_refused_at_the_start(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    migrate(f"sqlite:///{data / 'vantage.sqlite3'}")  # at the newest schema: nothing to migrate
    (data / "vantage.sqlite3").chmod(0o444)
    done = _serve(data)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert f"vantage: error: cannot write to the database sqlite:///{data}" in done.stderr
    assert "readonly database" in done.stderr


def test_a_blob_folder_the_server_cannot_write_is_refused_at_the_start(tmp_path):
    data = tmp_path / "data"
    (data / "blobs").mkdir(parents=True)
    (data / "blobs").chmod(0o555)
    done = _serve(data)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert (
        f"vantage: error: cannot write panorama images into {data / 'blobs'}: Permission denied"
        in done.stderr
    )


def test_build_folders_a_killed_process_left_are_removed_and_no_others(tmp_path):
    from server.missions.export import ABANDONED_BUILD_AGE_S, remove_abandoned_builds

    old = os.path.getmtime(tmp_path) - ABANDONED_BUILD_AGE_S - 60
    folders = {
        "derived/.mission-1-5-5-k2j3": True,  # an archive's build, abandoned
        "exports/mission-1-5-5/.mcap-9x8y": True,  # an MCAP export's, abandoned
        "derived/mission-1-5-5": False,  # a finished build
        "derived/.mission-2-3-9-fresh": False,  # one that may still be under way
    }
    for name, abandoned in folders.items():
        (tmp_path / name).mkdir(parents=True)
        (tmp_path / name / "map.yaml").write_text("image: map.pgm\n")
        if abandoned or not name.endswith("fresh"):
            for path in (tmp_path / name / "map.yaml", tmp_path / name):
                os.utime(path, (old, old))
    assert remove_abandoned_builds(tmp_path) == 2
    assert {n: not (tmp_path / n).exists() for n in folders} == folders
