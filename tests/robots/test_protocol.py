"""The robot protocol's wire format: round trips and refusals of malformed frames."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from server.robots import protocol as p


def test_text_messages_round_trip():
    for message in (
        p.Hello(protocol=1, token="abcdefgh12"),
        p.Pose(x=1.5, y=-2.0, yaw=0.25),
        p.Heartbeat(seq=7),
    ):
        assert p.parse_robot_text(p.encode_text(message)) == message
    goal = p.Goal(goal_id=3, x=1.0, y=2.0, path=((0.0, 0.0), (1.0, 2.0)))
    assert p.parse_server_text(p.encode_text(goal)) == goal
    stop = p.Stop(reason="operator stop")
    assert p.parse_server_text(p.encode_text(stop)) == stop


@pytest.mark.parametrize(
    "text",
    [
        '{"type": "hello", "protocol": 1}',
        '{"type": "teleport"}',
        "[]",
        "{",
        '{"type": "pose"}',
        '{"type": "pose", "x": 1, "y": 2, "yaw": 0, "extra": 1}',
    ],
)
def test_malformed_text_is_a_protocol_error(text):
    with pytest.raises(p.ProtocolError):
        p.parse_robot_text(text)


def test_panorama_frame_round_trip_and_scan():
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    ranges = np.where(np.arange(360) % 7 == 0, np.nan, 2.5)
    frame = p.panorama_frame(
        4, 1.0, 2.0, 0.5, b"\x89PNGcolor", b"\x89PNGdepth", angles, ranges, width=256, height=34
    )
    header, payloads = p.decode_binary(frame)
    assert isinstance(header, p.PanoramaUpload)
    assert (header.index, header.x, header.width) == (4, 1.0, 256)
    assert payloads["color"] == b"\x89PNGcolor" and payloads["depth"] == b"\x89PNGdepth"
    a, r = p.decode_scan(payloads["scan"])
    np.testing.assert_allclose(a, angles, atol=1e-6)
    np.testing.assert_array_equal(np.isnan(r), np.isnan(ranges))
    # Protocol overhead, images aside: the typed header and a float32 scan.
    assert len(frame) - len(payloads["color"]) - len(payloads["depth"]) < 5 * 1024


def test_malformed_binary_frames_are_refused():
    good = p.panorama_frame(0, 0, 0, 0, b"c", b"d", [0.0], [1.0], width=8, height=2)
    with pytest.raises(p.ProtocolError, match="magic"):
        p.decode_binary(b"XXXX" + good[4:])
    with pytest.raises(p.ProtocolError, match="does not fit"):
        p.decode_binary(good[:4] + struct.pack("<I", 10**6) + good[8:])
    with pytest.raises(p.ProtocolError, match="parts say"):
        p.decode_binary(good + b"trailing")
    with pytest.raises(p.ProtocolError, match="parts say"):
        p.decode_binary(good[:-2])
    head = json.dumps({"type": "virus", "parts": []}).encode()
    with pytest.raises(p.ProtocolError, match="unknown"):
        p.decode_binary(p.BINARY_MAGIC + struct.pack("<I", len(head)) + head)
    with pytest.raises(p.ProtocolError):
        p.decode_scan(b"\0" * 7)
    with pytest.raises(p.ProtocolError):
        p.encode_binary(
            p.PatchHeader(robot="a", index=0, parts=(p.Part(name="patch", bytes=3),)),
            {"patch": b"12"},
        )
