"""The self-describing archive on a real server: README.md with this mission's projection
numbers, a camera model and T_map_panorama per panorama, every planner threshold, the
optional MCAP and E57 members, and clear errors."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pye57
import pytest
from live_server import lab_mission
from mcap.reader import make_reader

from server.explore.planners import PlannerOptions
from server.missions.parameters import options_document


def test_extras_are_members_with_checksums_and_equal_the_downloads(mission):
    zf = mission["zip"]
    names = zf.namelist()
    assert names[0] == "README.md" and names[-1] == "manifest.json"
    assert names[-3:-1] == ["mission.mcap", "mission.e57"]
    files = json.loads(zf.read("manifest.json"))["files"]
    for kind in ("mcap", "e57"):
        data = zf.read(f"mission.{kind}")
        assert data == mission[kind].read_bytes()
        assert files[f"mission.{kind}"]["sha256"] == hashlib.sha256(data).hexdigest()


def test_readme_names_every_file_and_this_missions_projection(mission):
    readme = mission["zip"].read("README.md").decode()
    for name in (
        "captures.json",
        "map/layers.npy",
        "pointcloud.ply",
        "mission.mcap",
        "mission.e57",
    ):
        assert f"`{name}`" in readme
    assert "theta = yaw + pi - 2 pi (u + 0.5) / 128" in readme
    assert f"yaw + {math.degrees(math.pi - math.pi / 128):.4f} deg" in readme
    assert "min_reward" in readme and "T_map_panorama" in readme


def test_each_panorama_has_a_camera_model_and_its_pose_matrix(mission):
    zf = mission["zip"]
    for c in mission["captures"]["captures"]:
        doc = json.loads(
            zf.read(f"panoramas/{mission['robot_names'][c['robot']]}/{c['index']}.json")
        )
        T = np.array(doc["T_map_panorama"])
        assert T.shape == (4, 4)
        np.testing.assert_allclose(T[:3, 3], [doc["x"], doc["y"], doc["camera_height_m"]])
        # The centre column looks along the robot's heading: +x of the panorama frame.
        ahead = T[:3, :3] @ [1.0, 0.0, 0.0]
        assert math.atan2(ahead[1], ahead[0]) == pytest.approx(
            math.remainder(doc["yaw"], 2 * math.pi), abs=1e-9
        )
        camera = doc["camera"]
        assert (camera["model"], camera["width"], camera["height"]) == (
            "cylindrical",
            doc["width"],
            doc["height"],
        )
        assert camera["pixel_width_rad"] == pytest.approx(2 * math.pi / doc["width"])


def test_manifest_has_every_planner_threshold(mission):
    parameters = json.loads(mission["zip"].read("manifest.json"))["parameters"]
    assert set(parameters["planner_options"]) == set(options_document(PlannerOptions()))
    assert "min_reward" in parameters["planner_options"]


def test_plain_archive_has_no_extras_and_bad_include_is_a_422(client, mission):
    mid = mission["id"]
    plain = client.get(f"/api/missions/{mid}/archive")
    assert plain.status_code == 200 and b"mission.mcap" not in plain.content[-4096:]
    bad = client.get(f"/api/missions/{mid}/archive", params={"include": "mcap,ply"})
    assert bad.status_code == 422
    assert "'ply'" in bad.json()["detail"] and "mcap, e57" in bad.json()["detail"]
    for path in ("mission.mcap", "mission.e57", "archive?include=e57"):
        missing = client.get(f"/api/missions/999999/{path}")
        assert missing.status_code == 404 and "no mission" in missing.json()["detail"]


def test_a_mission_without_panoramas_exports_empty_files(client, tmp_path):
    """A mission that has not started: the bag holds the robots' start frames only and the
    E57 no scan; neither is an error."""
    created = client.post("/api/missions", json=lab_mission("empty")).json()
    mcap = tmp_path / "empty.mcap"
    mcap.write_bytes(client.get(f"/api/missions/{created['id']}/mission.mcap").content)
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    assert [c.topic for c in summary.channels.values()] == ["/tf"]
    e57 = client.get(f"/api/missions/{created['id']}/mission.e57")
    assert e57.status_code == 200
    (tmp_path / "empty.e57").write_bytes(e57.content)
    with pye57.E57(str(tmp_path / "empty.e57")) as reader:
        assert reader.scan_count == 0
