"""The `vantage` commands refuse bad input in one line naming it, with exit status 2, before
they start anything: each case here was a traceback, a silent run, or a late refusal."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROBOT_URL = "ws://127.0.0.1:9/api/robots/connect"  # never reached: refused before connecting


def vantage(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), **(env or {})}
    cmd = [sys.executable, "-m", "server.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


def assert_refused(done: subprocess.CompletedProcess, says: str) -> None:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert says in lines[0]


def _captures_folder(root: Path, doc) -> str:
    folder = root / "run"
    folder.mkdir()
    (folder / "captures.json").write_text(json.dumps(doc))
    return str(folder)


CAPTURE = {"robot": 0, "index": 0, "x": 1.0, "y": 1.0, "yaw": 0.0, "t": 36.0}
EXPORTS = {
    "a list": ([1, 2], "not a captures document"),
    "captures a string": ({"captures": "abc"}, "not a captures document"),
    "no x": (
        {"captures": [{k: v for k, v in CAPTURE.items() if k != "x"}]},
        "capture 0 has no 'x'",
    ),
    "yaw a string": ({"captures": [{**CAPTURE, "yaw": "abc"}]}, "capture 0 'yaw' must be a finite"),
    "x NaN": ({"captures": [{**CAPTURE, "x": float("nan")}]}, "capture 0 'x' must be a finite"),
    "robot a float": (
        {"captures": [{**CAPTURE, "robot": 0.5}]},
        "capture 0 'robot' must be a whole",
    ),
}


@pytest.mark.parametrize("case", sorted(EXPORTS))
def test_export_names_the_fault_in_a_captures_json(tmp_path, case):
    doc, says = EXPORTS[case]
    folder = _captures_folder(tmp_path, doc)
    for fmt in ("mcap", "zip"):
        assert_refused(vantage("export", folder, "--format", fmt, cwd=tmp_path), says)


ARGUMENTS = {
    "explore: a panorama wider than the paper's": (
        ("explore", "--world", "lab", "--panorama-width", "1000000000000", "--out", "o"),
        "argument --panorama-width: at most 8229 px",
    ),
    "explore: --match-panoramas for another planner": (
        ("explore", "--world", "lab", "--match-panoramas", "3", "--no-images", "--out", "o"),
        "--match-panoramas is for augmented-frontier, not angle",
    ),
    "evaluate: a NaN threshold": (
        ("evaluate", "--world", "lab", "--captures", "c.json", "--threshold", "nan"),
        "--threshold >= 0, both finite numbers",
    ),
    "benchmark: a NaN option": (
        ("benchmark", "--worlds", "lab", "--set", "refine_reward=nan", "--out", "b"),
        "--set: refine_reward takes a finite number, got 'nan'",
    ),
    "benchmark: --figures a file": (
        ("benchmark", "--worlds", "lab", "--figures", "a-file", "--out", "b"),
        "--figures a-file is a file, not a folder",
    ),
    "serve: --data-dir a file": (
        ("serve", "--port", "1", "--data-dir", "a-file"),
        "--data-dir a-file is a file, not a folder",
    ),
    "serve: a port past 65535": (("serve", "--port", "70000"), "a TCP port is 0-65535"),
    "robot: an http URL": (
        ("robot", "--sim", "--world", "lab", "--token", "t" * 16, "--server", "http://h:1/api"),
        "--server must be a ws:// or wss:// URL, got 'http://h:1/api' (the robot endpoint",
    ),
    "robot: a token too short": (
        ("robot", "--sim", "--world", "lab", "--token", "wrong", "--server", ROBOT_URL),
        "--token is not a robot token (string should have at least 8 characters)",
    ),
    "robot: a negative seed": (
        ("robot", "--sim", "--world", "lab", "--seed", "-4", "--server", ROBOT_URL),
        "argument --seed: must be >= 0, got -4",
    ),
    "robot: a negative time scale": (
        ("robot", "--sim", "--world", "lab", "--time-scale", "-1", "--server", ROBOT_URL),
        "argument --time-scale: must be a finite number >= 0",
    ),
    "robot: --sim and --ros2": (
        (
            "robot",
            "--sim",
            "--ros2",
            "tcp/1.2.3.4:7447",
            "--token",
            "t" * 16,
            "--server",
            ROBOT_URL,
        ),
        "give --sim or --ros2, not both",
    ),
}


@pytest.mark.parametrize("case", sorted(ARGUMENTS))
def test_arguments_no_run_can_use_are_refused_before_it_starts(tmp_path, case):
    args, says = ARGUMENTS[case]
    (tmp_path / "a-file").write_text("not a folder")
    (tmp_path / "c.json").write_text(json.dumps({"captures": [CAPTURE]}))
    assert_refused(vantage(*args, cwd=tmp_path), says)


def test_serve_names_a_database_it_cannot_open_and_hides_its_password(tmp_path):
    url = "postgresql+nodriver://user:secret@db.example/vantage"
    done = vantage("serve", "--port", "1", env={"VANTAGE_DATABASE_URL": url}, cwd=tmp_path)
    assert_refused(done, "cannot open the database postgresql+nodriver://user:***@db.example")
    assert "VANTAGE_DATABASE_URL" in done.stderr and "secret" not in done.stderr


def test_serve_on_a_port_in_use_says_so_before_it_starts(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        done = vantage("serve", "--port", port, "--data-dir", "d", cwd=tmp_path)
    assert_refused(done, f"cannot listen on 127.0.0.1:{port}: Address already in use")
    assert not (tmp_path / "d" / "vantage.sqlite3").exists()  # refused before the database


def test_ctrl_c_during_a_benchmark_is_one_line_and_status_130(tmp_path):
    """A terminal's Ctrl-C reaches the command and its pool's workers (one process group);
    the traceback of each is gone, the runs written are kept."""
    cmd = [sys.executable, "-m", "server.cli", "benchmark", "--worlds", "willow", "--seeds", "2"]
    cmd += ["--planners", "angle", "--jobs", "2", "--out", "b", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    deadline = time.monotonic() + 60
    while not (tmp_path / "b" / "runs").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1)
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("vantage: interrupted; what was written")
