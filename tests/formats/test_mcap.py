"""The mission's MCAP read back by two independent readers (mcap-ros2-support and rosbags):
every topic, its message count, and one decoded value of each message type checked against
the archive and the decision log."""

from __future__ import annotations

import io
import math
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image
from rosbags.highlevel import AnyReader

from server.missions.formats.mcap_export import topic_of
from server.robots.camera import SCAN_BEAMS

TYPES = {
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/candidates": "visualization_msgs/msg/MarkerArray",
}
PER_ROBOT = {
    "goal_pose": "geometry_msgs/msg/PoseStamped",
    "color": "sensor_msgs/msg/CompressedImage",
    "depth": "sensor_msgs/msg/CompressedImage",
    "points": "sensor_msgs/msg/PointCloud2",
    "scan": "sensor_msgs/msg/LaserScan",
}


@pytest.fixture(scope="module")
def bag(mission) -> dict[str, list]:
    """{topic: [(log_time_ns, schema name, decoded message), ...]} by mcap-ros2-support."""
    out = defaultdict(list)
    with open(mission["mcap"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out[channel.topic].append((message.log_time, schema.name, decoded))
    return dict(out)


@pytest.fixture(scope="module")
def rosbags_bag(mission) -> dict[str, list]:
    """The same file by rosbags: {topic: [(timestamp, msgtype, message), ...]}."""
    out = defaultdict(list)
    with AnyReader([Path(mission["mcap"])]) as reader:
        for connection, stamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            out[connection.topic].append((stamp, connection.msgtype, message))
    return dict(out)


def expected_counts(mission) -> dict[str, int]:
    captures = mission["captures"]["captures"]
    per_robot = Counter(mission["robot_names"][c["robot"]] for c in captures)
    goals = Counter(d["robot"] for d in mission["decisions"] if d["goal"] is not None)
    counts = {
        "/map": len(captures),
        "/tf": 1 + len(captures),  # the starts, then a robot's frames at each panorama
        "/candidates": sum(1 for d in mission["decisions"] if d["candidates"]),
    }
    for robot, n in per_robot.items():
        for kind in ("color", "depth", "points", "scan"):
            counts[topic_of(kind, robot)] = n
    for robot, n in goals.items():
        counts[topic_of("goal_pose", robot)] = n
    return counts


def test_every_topic_and_count_in_both_readers(mission, bag, rosbags_bag):
    counts = expected_counts(mission)
    assert {t: len(m) for t, m in bag.items()} == counts
    assert {t: len(m) for t, m in rosbags_bag.items()} == counts
    for topic, messages in bag.items():
        kind = next((k for k in PER_ROBOT if topic.endswith(topic_of(k, "x")[2:])), None)
        want = TYPES.get(topic) or PER_ROBOT[kind]
        assert {schema for _, schema, _ in messages} == {want}, topic
        assert {t for _, t, _ in rosbags_bag[topic]} == {want}, topic
        assert [t for t, _, _ in messages] == [t for t, _, _ in rosbags_bag[topic]]


def test_last_map_is_the_archives_explored_map(mission, bag, rosbags_bag):
    grey = np.asarray(Image.open(io.BytesIO(mission["zip"].read("map/map.pgm"))))
    expected = np.select([grey == 0, grey == 254], [100, 0], -1).astype(np.int8)[::-1]
    for _, _, grid in (bag["/map"][-1], rosbags_bag["/map"][-1]):
        assert (grid.info.height, grid.info.width) == expected.shape
        assert grid.info.resolution == pytest.approx(0.05)
        assert grid.header.frame_id == "map"
        np.testing.assert_array_equal(
            np.asarray(grid.data, np.int8).reshape(expected.shape), expected
        )
    last = mission["captures"]["captures"][-1]["t"]  # rounded to ms in captures.json
    assert bag["/map"][-1][0] == pytest.approx(last * 1e9, abs=1e6)


def test_robot_frames_follow_the_captures(mission, bag, rosbags_bag):
    captures = mission["captures"]["captures"]
    for (_, _, tf), (_, _, tf2), c in zip(
        bag["/tf"][1:], rosbags_bag["/tf"][1:], captures, strict=True
    ):
        base, camera = tf.transforms
        assert (base.header.frame_id, base.child_frame_id) == (
            "map",
            f"{mission['robot_names'][c['robot']]}/base_link",
        )
        assert camera.child_frame_id == f"{mission['robot_names'][c['robot']]}/panorama"
        assert (base.transform.translation.x, base.transform.translation.y) == pytest.approx(
            (c["x"], c["y"]), abs=1e-4
        )
        q = base.transform.rotation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(c["yaw"], abs=1e-5)
        assert camera.transform.translation.z == pytest.approx(0.5)
        assert tf2.transforms[0].transform.translation.x == base.transform.translation.x


def test_goals_and_candidates_are_the_decision_log(mission, bag, rosbags_bag):
    decision = next(d for d in mission["decisions"] if d["goal"] is not None and d["candidates"])
    topic = topic_of("goal_pose", decision["robot"])
    goals = [(m.pose.position.x, m.pose.position.y) for _, _, m in bag[topic]]
    assert tuple(decision["goal"]) in [pytest.approx(g) for g in goals]
    assert [m.pose.position.x for _, _, m in rosbags_bag[topic]] == [g[0] for g in goals]
    _, _, markers = bag["/candidates"][0]
    first = next(d for d in mission["decisions"] if d["candidates"])
    best = first["candidates"][0]
    texts = [m for m in markers.markers if m.type == 9]
    assert texts[0].text == f"{best['reward']:.1f}"
    assert (texts[0].pose.position.x, texts[0].pose.position.y) == pytest.approx(
        (best["x"], best["y"])
    )
    assert markers.markers[0].action == 3  # DELETEALL before the new candidates
    _, _, markers2 = rosbags_bag["/candidates"][0]
    assert markers2.markers[2].text == texts[0].text


def test_images_are_the_archives_pngs(mission, bag, rosbags_bag):
    c = mission["captures"]["captures"][0]
    folder = f"panoramas/{mission['robot_names'][c['robot']]}/{c['index']}"
    for kind in ("color", "depth"):
        topic = topic_of(kind, mission["robot_names"][c["robot"]])
        _, _, image = bag[topic][0]
        assert image.format == "png"
        assert image.header.frame_id == f"{mission['robot_names'][c['robot']]}/panorama"
        assert bytes(image.data) == mission["zip"].read(f"{folder}_{kind}.png")
        assert bytes(rosbags_bag[topic][0][2].data) == bytes(image.data)
    depth = np.asarray(
        Image.open(
            io.BytesIO(bytes(bag[topic_of("depth", mission["robot_names"][c["robot"]])][0][2].data))
        )
    )
    assert depth.dtype == np.uint16 or depth.max() > 255  # 16-bit millimetres


def test_clouds_and_scans_decode(mission, bag, rosbags_bag):
    robot = mission["robot_names"][mission["captures"]["captures"][0]["robot"]]
    _, _, cloud = bag[topic_of("points", robot)][0]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "rgb"]
    block = np.frombuffer(bytes(cloud.data), dtype="<f4").reshape(cloud.width, 4)
    ply = mission["ply"]
    # The first panorama's points are all in the PLY: it keeps the first point per voxel.
    first = np.stack([ply["x"], ply["y"], ply["z"]], axis=1)
    keys = {tuple(p) for p in np.round(first, 5).tolist()}
    assert all(tuple(p) in keys for p in np.round(block[:50, :3], 5).tolist())
    rgb = block[:, 3].view("<u4")
    index = {tuple(p): i for i, p in enumerate(np.round(first, 5).tolist())}
    k = index[tuple(np.round(block[0, :3], 5).tolist())]
    assert ((rgb[0] >> 16) & 255, (rgb[0] >> 8) & 255, rgb[0] & 255) == (
        ply["red"][k],
        ply["green"][k],
        ply["blue"][k],
    )
    assert bytes(rosbags_bag[topic_of("points", robot)][0][2].data) == bytes(cloud.data)
    _, _, scan = bag[topic_of("scan", robot)][0]
    assert scan.header.frame_id == f"{robot}/base_link"
    assert len(scan.ranges) == SCAN_BEAMS
    assert scan.angle_increment == pytest.approx(2 * math.pi / SCAN_BEAMS)
    assert scan.range_max == pytest.approx(4.5)
    assert 0 < np.median(scan.ranges) <= 4.5
    np.testing.assert_array_equal(
        rosbags_bag[topic_of("scan", robot)][0][2].ranges, np.asarray(scan.ranges, np.float32)
    )
