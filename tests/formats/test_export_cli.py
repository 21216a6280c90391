"""`vantage export` as a user runs it: a `vantage explore` folder and a stored mission of a
server's data folder, to MCAP, E57 and zip; bad input is one line and exit status 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pye57
import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[2]


def vantage(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "server.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd, timeout=300)


def topics(path: Path) -> dict[str, int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {
        summary.channels[k].topic: n for k, n in summary.statistics.channel_message_counts.items()
    }


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "lab"
    done = vantage("explore", "--world", "lab", "--max-panoramas", "2", "--panorama-width",
                   "64", "--quiet", "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out


def test_a_run_folder_exports_to_each_format(run):
    for fmt in ("mcap", "e57", "zip"):
        done = vantage("export", str(run), "--format", fmt)
        assert done.returncode == 0, done.stderr
    counts = topics(run / "mission.mcap")
    assert counts["/map"] == 1  # a run folder keeps only the final map
    assert counts["/robot_0/panorama/color/compressed"] == 2
    assert counts["/robot_0/scan"] == 2  # from the depth panoramas' horizon rows
    with pye57.E57(str(run / "mission.e57")) as e57:
        assert e57.scan_count == 2
    zf = zipfile.ZipFile(run / "lab.zip")
    names = zf.namelist()
    assert names[0] == "README.md" and "panoramas/0/1_depth.png" in names
    meta = json.loads(zf.read("panoramas/0/1.json"))
    assert meta["camera"]["width"] == 64 and len(meta["T_map_panorama"]) == 4
    manifest = json.loads(zf.read("manifest.json"))
    assert "refine_reward" in manifest["parameters"]["planner_options"]
    assert "`map.yaml, map.pgm`" in zf.read("README.md").decode()
    assert "mission.mcap" not in names  # an earlier export is not packed again


def test_a_stored_mission_exports_from_the_data_folder(server, mission, tmp_path):
    out = tmp_path / "m.mcap"
    done = vantage("export", str(mission["id"]), "--data-dir", str(server.data_dir),
                   "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert topics(out) == topics(mission["mcap"])
    done = vantage("export", str(mission["id"]), "--data-dir", str(server.data_dir),
                   "--format", "zip", "--include", "e57", "--out", str(tmp_path))  # fmt: skip
    assert done.returncode == 0, done.stderr
    names = zipfile.ZipFile(tmp_path / f"mission-{mission['id']}.zip").namelist()
    assert "mission.e57" in names and "mission.mcap" not in names


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["nowhere"], "neither a `vantage explore` folder nor a mission id"),
        (["7", "--data-dir", "{tmp}"], "no Vantage database at"),
        (["{tmp}"], "has no captures.json"),
        (["{tmp}", "--format", "zip", "--include", "ply"], "unknown include value(s) 'ply'"),
    ],
)
def test_bad_input_is_one_line(tmp_path, args, message):
    done = vantage("export", *(a.format(tmp=tmp_path) for a in args))
    assert done.returncode == 2
    assert done.stderr.startswith("vantage: error: ") and message in done.stderr
    assert "Traceback" not in done.stderr


def test_an_unknown_mission_id_is_named(server):
    done = vantage("export", "999999", "--data-dir", str(server.data_dir))
    assert done.returncode == 2 and "no mission 999999" in done.stderr


@pytest.mark.parametrize("kind", ["mcap", "e57", "zip"])
def test_an_output_that_cannot_be_written_is_one_line_for_every_format(run, tmp_path, kind):
    """libE57 raised its own error, a page of debug text, where the others say one line."""
    out = tmp_path / "missing" / f"x.{kind}"
    done = vantage("export", str(run), "--format", kind, "--out", str(out))
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == f"vantage: error: cannot write {out}: No such file or directory"


def test_a_run_folders_scan_has_no_return_as_infinity(run, tmp_path):
    """A horizon column with depth 0 (nothing within range) is +inf in the LaserScan, as the
    stored planning scans have it (REP 117); a 0 above range_min 0 reads as a hit."""
    import shutil

    import numpy as np
    from PIL import Image

    from server.missions.formats.source import from_folder, horizon_scan

    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    depth_path = copy / "panoramas" / "0" / "0_depth.png"
    depth = np.asarray(Image.open(depth_path)).astype(np.uint16)
    depth[:, :10] = 0  # no return in the first ten columns
    Image.fromarray(depth).save(depth_path)
    panorama = from_folder(copy).panoramas[0]
    _angles, ranges = horizon_scan(panorama)
    assert np.all(np.isinf(ranges[:10]))
    assert np.all(ranges > 0) and np.isfinite(ranges[10:]).any()  # no 0 anywhere
