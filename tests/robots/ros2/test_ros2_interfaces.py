"""CDR, key expressions, YAML settings and sensor decoding of the ROS 2 adapter."""

from __future__ import annotations

import math
import struct
import subprocess
import sys

import numpy as np
import pytest
from live_server import REPO

from server.robots.ros2 import interfaces as ri
from server.robots.ros2.config import ConfigError, Ros2Config, load_config
from server.robots.ros2.keys import ActionKeys, key_of
from server.robots.ros2.sensors import (
    ImageError,
    PoseError,
    PoseTracker,
    color_array,
    compose,
    depth_array,
    image_msg,
)

CDR_LE = b"\x00\x01\x00\x00"


def test_send_goal_response_from_hand_written_cdr():
    # bool accepted, 3 bytes padding to the int32 sec, uint32 nanosec.
    data = CDR_LE + b"\x01\x00\x00\x00" + struct.pack("<iI", 5, 7)
    msg = ri.decode(data, f"{ri.NAVIGATE_TO_POSE}_SendGoal_Response")
    assert msg.accepted and (msg.stamp.sec, msg.stamp.nanosec) == (5, 7)
    assert ri.encode(msg, f"{ri.NAVIGATE_TO_POSE}_SendGoal_Response") == data


def test_goal_status_is_read_whatever_the_distros_result():
    # Humble's result is std_msgs/Empty (one uint8); Jazzy's has error codes: status first.
    assert ri.goal_status(CDR_LE + b"\x06\x00") == ri.GoalStatus.ABORTED
    jazzy = ri.make(
        f"{ri.SPIN}_GetResult_Response",
        status=4,
        result=ri.make(f"{ri.SPIN}_Result", total_elapsed_time=ri.duration(1.5), error_code=0),
    )
    assert ri.goal_status(ri.encode(jazzy, f"{ri.SPIN}_GetResult_Response")) == 4
    with pytest.raises(ri.CdrError, match="no status"):
        ri.goal_status(CDR_LE)


def test_navigate_request_round_trip_and_layout():
    gid = bytes(range(16))
    data = ri.navigate_request(gid, "map", 1.5, -2.0, math.pi / 3, 12.25)
    assert data[:4] == CDR_LE and data[4:20] == gid  # the UUID's 16 bytes come first
    msg = ri.decode(data, f"{ri.NAVIGATE_TO_POSE}_SendGoal_Request").goal.pose
    assert msg.header.frame_id == "map" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (
        12,
        250_000_000,
    )
    assert (msg.pose.position.x, msg.pose.position.y) == (1.5, -2.0)
    assert ri.yaw_of(msg.pose.orientation) == pytest.approx(math.pi / 3, abs=1e-12)


def test_bad_cdr_names_the_type():
    with pytest.raises(ri.CdrError, match="not a CDR geometry_msgs/msg/PoseWithCovarianceStamped"):
        ri.decode(CDR_LE + b"\x01\x02", ri.POSE_WITH_COVARIANCE)


def test_bridge_keys():
    assert key_of("/amcl_pose") == "amcl_pose"
    assert key_of("/camera/color/image_raw", "/bot1") == "bot1/camera/color/image_raw"
    keys = ActionKeys.of("/navigate_to_pose", "bot1")
    assert keys.send_goal == "bot1/navigate_to_pose/_action/send_goal"
    assert keys.get_result == "bot1/navigate_to_pose/_action/get_result"
    assert keys.cancel_goal == "bot1/navigate_to_pose/_action/cancel_goal"
    assert keys.feedback == "bot1/navigate_to_pose/_action/feedback"
    with pytest.raises(ValueError, match="not a ROS name"):
        key_of("/")


def test_config_defaults_and_errors(tmp_path):
    assert load_config(None) == Ros2Config()
    assert Ros2Config().pose.amcl_topic == "/amcl_pose"
    good = tmp_path / "good.yaml"
    good.write_text("camera:\n  frames: 12\npose:\n  source: tf\n")
    config = load_config(good)
    assert config.camera.frames == 12 and config.pose.source == "tf"
    assert config.actions.navigate_to_pose == "/navigate_to_pose"
    cases = {
        "camera:\n  frames: many\n": "camera.frames: Input should be a valid integer",
        "camera:\n  fps: 3\n": "camera.fps: Extra inputs are not permitted",
        "pose:\n  source: odom\n": "pose.source: Input should be 'amcl_pose' or 'tf'",
        "- a\n- b\n": "must hold a mapping of sections, not list",
        "camera: [\n": "is not YAML",
    }
    for text, message in cases.items():
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
            load_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")


def test_cli_refuses_a_bad_config_in_one_line(tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("camera:\n  frames: 0\n")
    cmd = [sys.executable, "-m", "server.cli", "robot", "--ros2", "tcp/127.0.0.1:9"]
    cmd += ["--server", "ws://127.0.0.1:9/api/robots/connect", "--token", "x" * 12]
    done = subprocess.run(
        [*cmd, "--ros2-config", str(bad)], cwd=REPO, capture_output=True, text=True
    )
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert "camera.frames: Input should be greater than or equal to 1" in done.stderr


def test_colour_and_depth_images_from_hand_written_bytes():
    # 2 x 2 bgr8 with 2 bytes of row padding (step 8).
    data = bytes([3, 2, 1, 6, 5, 4, 0, 0, 9, 8, 7, 12, 11, 10, 0, 0])
    msg = ri.make(
        ri.IMAGE,
        header=ri.header("cam", 0.0),
        height=2,
        width=2,
        encoding="bgr8",
        is_bigendian=0,
        step=8,
        data=np.frombuffer(data, np.uint8),
    )
    assert color_array(msg).tolist() == [[[1, 2, 3], [4, 5, 6]], [[7, 8, 9], [10, 11, 12]]]
    big = struct.pack(">4H", 1000, 2500, 0, 65535)
    depth = ri.make(
        ri.IMAGE,
        header=ri.header("cam", 0.0),
        height=2,
        width=2,
        encoding="16UC1",
        is_bigendian=1,
        step=4,
        data=np.frombuffer(big, np.uint8),
    )
    assert np.allclose(depth_array(depth), [[1.0, 2.5], [0.0, 65.535]])
    metres = np.array([[0.5, np.nan], [np.inf, 3.25]], dtype=np.float32)
    assert depth_array(image_msg(metres, "32FC1", "cam", 0.0)).tolist() == [[0.5, 0], [0, 3.25]]
    with pytest.raises(ImageError, match="colour encoding 'yuv422'"):
        color_array(image_msg(np.zeros((2, 2, 3), np.uint8), "yuv422", "cam", 0.0))
    short = ri.make(
        ri.IMAGE,
        header=ri.header("cam", 0.0),
        height=4,
        width=2,
        encoding="rgb8",
        is_bigendian=0,
        step=6,
        data=np.zeros(6, np.uint8),
    )
    with pytest.raises(ImageError, match="rgb8 image 2 x 4, step 6: 6 bytes"):
        color_array(short)


def test_compose_matches_homogeneous_matrices():
    rng = np.random.default_rng(3)

    def matrix(x, y, yaw):
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[c, -s, x], [s, c, y], [0, 0, 1]])

    for _ in range(50):
        a, b = rng.uniform(-4, 4, 3), rng.uniform(-4, 4, 3)
        x, y, yaw = compose(a, b)
        assert np.allclose(matrix(x, y, yaw), matrix(*a) @ matrix(*b))


def test_pose_tracker_says_what_is_missing():
    tracker = PoseTracker("tf", "map", "odom", "base_link")
    with pytest.raises(PoseError, match="no pose received yet"):
        tracker.pose(1.0)
    odom_only = ri.make(ri.TF_MESSAGE, transforms=[])
    tracker.feed(ri.encode(odom_only, ri.TF_MESSAGE))
    with pytest.raises(PoseError, match="no map -> odom -> base_link chain"):
        tracker.pose(1.0)


def test_goal_failed_message_parses_strictly():
    from server.robots import protocol

    text = '{"type": "goal_failed", "goal_id": 3, "reason": "Nav2 aborted the goal (1.00, 2.00)"}'
    message = protocol.parse_robot_text(text)
    assert isinstance(message, protocol.GoalFailed) and message.goal_id == 3
    assert protocol.parse_robot_text(protocol.encode_text(message)) == message
    with pytest.raises(protocol.ProtocolError, match=r"goal_failed\.goal_id"):
        protocol.parse_robot_text('{"type": "goal_failed", "goal_id": "3"}')
