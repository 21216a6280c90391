"""The robot protocol's wire format: round trips and refusals of malformed frames."""

from __future__ import annotations

import io
import json
import re
import struct
import zlib

import numpy as np
import pytest
from PIL import Image
from pngs import png_of, raw_png

from server.robots import checks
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


@pytest.mark.parametrize("encoding", ["f32", "u16mm"])
def test_panorama_frame_round_trip_and_scan(encoding):
    angles = np.linspace(0, 2 * np.pi, 1440, endpoint=False)
    ranges = np.where(np.arange(1440) % 7 == 0, np.nan, 2.5 + np.arange(1440) * 1e-3)
    ranges[5] = np.inf
    frame = p.panorama_frame(
        4, 1.0, 2.0, 0.5, b"\x89PNGcolor", b"\x89PNGdepth", angles, ranges, width=256,
        height=34, scan_encoding=encoding,
    )  # fmt: skip
    header, payloads = p.decode_binary(frame)
    assert isinstance(header, p.PanoramaUpload)
    assert (header.index, header.x, header.width, header.scan_encoding) == (4, 1.0, 256, encoding)
    assert payloads["color"] == b"\x89PNGcolor" and payloads["depth"] == b"\x89PNGdepth"
    a, r = p.decode_scan(payloads["scan"], encoding=encoding)
    np.testing.assert_allclose(a, angles, atol=1e-6)
    np.testing.assert_array_equal(np.isnan(r), np.isnan(ranges))
    assert r[5] == np.inf
    finite = np.isfinite(ranges)
    np.testing.assert_allclose(
        r[finite], ranges[finite], atol=0.0005 if encoding == "u16mm" else 1e-6
    )
    # Both decode to float32 values, the layout the server stores.
    np.testing.assert_array_equal(r[finite], r[finite].astype(np.float32))
    # Protocol overhead, images aside: the typed header and the scan. A 1440-beam scan in
    # whole millimetres is 2.9 KB; as float32 pairs it is 11.5 KB.
    overhead = len(frame) - len(payloads["color"]) - len(payloads["depth"])
    assert overhead < 5 * 1024 if encoding == "u16mm" else overhead > 11 * 1024


def test_u16mm_scans_follow_their_conventions():
    angles = -np.pi + np.arange(4) * 0.5
    data = p.encode_scan(angles, [np.nan, np.inf, 0.0004, 65.6], "u16mm")
    assert len(data) == 8 + 4 * 2
    mm = np.frombuffer(data[8:], dtype="<u2")
    # NaN: no reading (0); +inf: no return (65535); a reading is at least 1 mm, at most 65534.
    assert mm.tolist() == [p.NO_READING_MM, p.NO_RETURN_MM, 1, 65534]
    a, r = p.decode_scan(data, encoding="u16mm")
    np.testing.assert_allclose(a, angles, atol=1e-6)
    assert np.isnan(r[0]) and r[1] == np.inf and r[2] == pytest.approx(0.001)
    # An exact z_max survives; a millimetre more does not.
    at_limit = p.encode_scan([0.0, 0.1], [4.5, 1.0], "u16mm")
    assert p.decode_scan(at_limit, z_max_m=4.5, encoding="u16mm")[1][0] == pytest.approx(4.5)
    with pytest.raises(p.ProtocolError, match=r"4\.501 m is beyond z_max_m = 4\.5 m"):
        p.decode_scan(p.encode_scan([0.0, 0.1], [4.501, 1.0], "u16mm"), 4096, 4.5, "u16mm")


def test_bad_u16mm_scans_are_refused():
    with pytest.raises(p.ProtocolError, match="evenly spaced"):
        p.encode_scan([0.0, 0.1, 0.3], [1.0, 1.0, 1.0], "u16mm")
    for data in (b"", b"\0" * 8, b"\0" * 11):
        with pytest.raises(p.ProtocolError, match="u16mm scan part of"):
            p.decode_scan(data, encoding="u16mm")
    with pytest.raises(p.ProtocolError, match=r"1\.\.2 beams"):
        p.decode_scan(p.encode_scan([0.0, 0.1, 0.2], [1.0] * 3, "u16mm"), 2, None, "u16mm")
    nan_step = np.array([0.0, np.nan], dtype="<f4").tobytes() + b"\1\0"
    with pytest.raises(p.ProtocolError, match="finite"):
        p.decode_scan(nan_step, encoding="u16mm")
    too_far = np.array([0.0, 1.0], dtype="<f4").tobytes() + b"\1\0" * 20
    with pytest.raises(p.ProtocolError, match="within"):
        p.decode_scan(too_far, encoding="u16mm")
    with pytest.raises(p.ProtocolError, match="unknown scan encoding"):
        p.decode_scan(b"\0" * 16, encoding="f16")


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


# Validation at the boundary (docs/protocol.md, Validation) ---------------------------------

OFFICE = checks.MapBounds(-0.1, -0.1, 33.3, 20.1)


def upload(width=16, height=4, z_max_m=4.5, **images) -> tuple[p.PanoramaUpload, dict]:
    """A well-formed panorama upload, with any part replaced by `images`."""
    payloads = {
        "color": png_of(np.full((height, width, 3), 90, np.uint8)),
        "depth": png_of(np.full((height, width), 1500, np.uint16)),
        "scan": p.encode_scan(np.linspace(0, 6.28, 36), np.full(36, 1.5)),
        **images,
    }
    parts = tuple(p.Part(name=k, bytes=len(v)) for k, v in payloads.items())
    header = p.PanoramaUpload(
        index=0, x=1.0, y=2.0, yaw=0.0, width=width, height=height, z_max_m=z_max_m, parts=parts
    )
    return header, payloads


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity", "1e400"])
@pytest.mark.parametrize("field", ["x", "y", "yaw"])
def test_pose_floats_must_be_finite(field, value):
    fields = {"x": "1", "y": "2", "yaw": "0", field: value}
    text = '{"type": "pose", ' + ", ".join(f'"{k}": {v}' for k, v in fields.items()) + "}"
    with pytest.raises(p.ProtocolError, match=rf"pose\.{field}: Input should be a finite number"):
        p.parse_robot_text(text)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (
            '{"type": "pose", "x": "1.5", "y": 0, "yaw": 0}',
            "pose.x: Input should be a valid number",
        ),
        ('{"type": "pose", "x": true, "y": 0, "yaw": 0}', "pose.x: Input should be a valid number"),
        ('{"type": "pose", "x": 1, "y": 0, "yaw": 13}', "pose.yaw: Input should be less than"),
        ('{"type": "heartbeat", "seq": -1}', "heartbeat.seq: Input should be greater than"),
        ('{"type": "heartbeat", "seq": 2147483648}', "heartbeat.seq: Input should be less than"),
        ('{"type": "heartbeat", "seq": 1.5}', "heartbeat.seq: Input should be a valid integer"),
        ('{"type": "hello", "protocol": 1e9, "token": "abcdefgh12"}', "hello.protocol"),
        ("[" * 100_000, "recursion limit exceeded"),
    ],
)
def test_robot_text_is_typed_strictly_and_bounded(text, reason):
    with pytest.raises(p.ProtocolError, match=re.escape(reason)):
        p.parse_robot_text(text)


def test_server_messages_refuse_non_finite_values_too():
    with pytest.raises(ValueError, match="finite"):
        p.Goal(goal_id=1, x=0.0, y=0.0, path=((0.0, float("nan")),))
    welcome = p.Welcome(
        mission=1,
        robot="a",
        robot_index=0,
        world="office",
        pose=(1.0, 2.0, 0.0),
        next_index=0,
        panorama_width=128,
        heartbeat_seconds=10.0,
        max_message_bytes=1 << 26,
    )
    assert p.parse_server_text(p.encode_text(welcome)) == welcome


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"index": -1}, "index: Input should be greater than or equal to 0"),
        ({"index": p.MAX_INDEX + 1}, "index: Input should be less than or equal to 1000000"),
        ({"width": 0}, "width: Input should be greater than 0"),
        ({"height": 8193}, "height: Input should be less than or equal to 8192"),
        ({"width": 16384, "height": 4097}, "16384 x 4097 px is more than 67108864 pixels"),
        ({"x": float("nan")}, "x: Input should be a finite number"),
        ({"z_max_m": float("inf")}, "z_max_m: Input should be a finite number"),
        ({"z_max_m": 100.0}, "z_max_m: Input should be less than or equal to 65.535"),
        ({"vertical_fov_deg": 0.0}, "vertical_fov_deg: Input should be greater than 0"),
        ({"camera_height_m": -1.0}, "camera_height_m: Input should be greater than or equal"),
    ],
)
def test_panorama_header_bounds(change, reason):
    fields = {"index": 0, "x": 1.0, "y": 2.0, "yaw": 0.0, "width": 16, "height": 4, "parts": []}
    head = json.dumps({"type": "panorama", **fields, **change}).encode()
    frame = p.BINARY_MAGIC + struct.pack("<I", len(head)) + head
    with pytest.raises(p.ProtocolError, match=re.escape(reason)):
        p.decode_binary(frame)


@pytest.mark.parametrize(
    "head",
    [b"[1, 2]", b'{"type": ["panorama"]}', b"[" * 60_000, b"\xff\xfe", b'{"type": "patch"'],
)
def test_binary_headers_that_are_not_objects_are_refused(head):
    with pytest.raises(p.ProtocolError, match=r"not a JSON object|unknown binary frame type"):
        p.decode_binary(p.BINARY_MAGIC + struct.pack("<I", len(head)) + head)


def test_binary_parts_named_twice_are_refused():
    head = json.dumps(
        {"type": "patch", "robot": "a", "index": 0, "parts": [{"name": "patch", "bytes": 1}] * 2}
    ).encode()
    with pytest.raises(p.ProtocolError, match="names a part twice"):
        p.decode_binary(p.BINARY_MAGIC + struct.pack("<I", len(head)) + head + b"ab")


@pytest.mark.parametrize(
    ("x", "y", "inside"),
    [
        (1.5, 7.0, True),
        (-5.0, 25.0, True),  # within the 5 m margin
        (38.3, -5.1, True),
        (38.4, 7.0, False),
        (1.5, -5.2, False),
        (1e9, 7.0, False),
        (float("nan"), 7.0, False),
    ],
)
def test_poses_must_lie_on_the_map_or_within_its_margin(x, y, inside):
    if inside:
        checks.check_pose_in_map(x, y, OFFICE)
    else:
        with pytest.raises(p.ProtocolError, match="more than 5 m outside the map"):
            checks.check_pose_in_map(x, y, OFFICE)


def test_scan_ranges_nan_inf_and_z_max():
    angles = np.array([0.0, 1.0, 2.0, 3.0])
    # NaN = no reading, +inf = no return within z_max; a range of exactly z_max survives
    # the float32 rounding of 4.4 (4.400000095).
    ranges = np.array([np.nan, np.inf, 0.0, 4.4])
    _, r = p.decode_scan(p.encode_scan(angles, ranges), z_max_m=4.4)
    np.testing.assert_array_equal(np.isnan(r), [True, False, False, False])
    assert r[1] == np.inf
    with pytest.raises(p.ProtocolError, match=r"scan range 4\.500 m is beyond z_max_m = 4\.4 m"):
        p.decode_scan(p.encode_scan(angles, [1.0, 1.0, 4.5, 1.0]), z_max_m=4.4)
    for bad in (-np.inf, -0.5):
        with pytest.raises(p.ProtocolError, match="scan ranges must be >= 0"):
            p.decode_scan(p.encode_scan(angles, [1.0, bad, 1.0, 1.0]))
    for bad in (np.nan, np.inf, 13.0):
        with pytest.raises(p.ProtocolError, match="scan angles must"):
            p.decode_scan(p.encode_scan([0.0, bad, 2.0, 3.0], np.ones(4)))
    with pytest.raises(p.ProtocolError, match=r"not 1\.\.16384 beams"):
        p.decode_scan(p.encode_scan(np.zeros(16385), np.ones(16385)))
    with pytest.raises(p.ProtocolError, match=r"not 1\.\.16384 beams"):
        p.decode_scan(b"")


def test_a_well_formed_upload_passes_every_check():
    header, payloads = upload()
    angles, ranges = checks.check_panorama_parts(header, payloads)
    assert angles.shape == ranges.shape == (36,)
    checks.check_panorama_images(header, payloads)
    frame = p.encode_binary(header, payloads)
    assert p.decode_binary(frame) == (header, payloads)


def _garbage_png() -> bytes:
    return checks.PNG_MAGIC + np.random.default_rng(1).bytes(300)


def _with_byte(data: bytes, at: int, value: int) -> bytes:
    changed = bytearray(data)
    changed[at] = value
    return bytes(changed)


def _truncated_png() -> bytes:
    noisy = np.random.default_rng(2).integers(0, 255, (4, 16, 3), dtype=np.uint8)
    data = png_of(noisy)
    return data[: len(data) // 2]


@pytest.mark.parametrize(
    ("images", "reason"),
    [
        ({"color": b"GIF89a not a png"}, "panorama part color is not a PNG"),
        ({"depth": _garbage_png()}, "part depth is a PNG without its IHDR chunk"),
        (
            {"color": png_of(np.zeros((4, 15, 3), np.uint8))},
            "part color is 15 x 4 px, the header says 16 x 4",
        ),
        (
            {"color": raw_png(60000, 60000, 8, 2)},  # a decompression bomb's header
            "part color is 60000 x 60000 px, the header says 16 x 4",
        ),
        ({"color": raw_png(16, 4, 16, 2)}, "part color is a 16-bit RGB PNG, not 8-bit RGB"),
        ({"color": png_of(np.zeros((4, 16, 4), np.uint8))}, "is a 8-bit RGBA PNG, not 8-bit"),
        (
            {"depth": png_of(np.zeros((4, 16), np.uint8))},
            "part depth is a 8-bit greyscale PNG, not 16-bit greyscale",
        ),
        (
            {"depth": png_of(np.zeros((4, 16, 3), np.uint8))},
            "part depth is a 8-bit RGB PNG, not 16-bit greyscale",
        ),
        ({"scan": b"\0" * 7}, "scan part of 7 bytes is not 1..16384 beams"),
    ],
)
def test_image_parts_are_held_to_the_header_before_decoding(images, reason):
    header, payloads = upload(**images)
    with pytest.raises(p.ProtocolError, match=re.escape(reason)):
        checks.check_panorama_parts(header, payloads)
    if "scan" not in images:  # the decoding check repeats the cheap one
        with pytest.raises(p.ProtocolError, match=re.escape(reason)):
            checks.check_panorama_images(header, payloads)


@pytest.mark.parametrize(
    "image",
    [
        _truncated_png(),
        raw_png(16, 4, 8, 2, rows=b"\x07" * 10),  # too few rows, bad filter type
        raw_png(16, 4, 8, 2),  # no image data at all
        raw_png(16, 4, 8, 2, rows=bytes(49 * 3)),  # a complete zlib stream of 3 rows of 4
        raw_png(16, 4, 8, 2, rows=bytes(49 * 5)),  # a row too many
        _with_byte(raw_png(16, 4, 8, 2, rows=bytes(49 * 4)), 45, 0x55),  # zlib's data broken
    ],
)
def test_pngs_are_decoded_completely(image):
    header, payloads = upload(color=image)
    checks.check_panorama_parts(header, payloads)  # its IHDR is right
    with pytest.raises(p.ProtocolError, match="panorama part color is not a valid PNG"):
        checks.check_panorama_images(header, payloads)


@pytest.mark.parametrize(
    ("payloads", "reason"),
    [
        ({"color": b"", "scan": b""}, "needs parts color, depth, scan, not color, scan"),
        (
            {"color": b"", "depth": b"", "scan": b"", "thumb": b""},
            "not color, depth, scan, thumb",
        ),
    ],
)
def test_panorama_parts_must_be_exactly_color_depth_scan(payloads, reason):
    header, _ = upload()
    with pytest.raises(p.ProtocolError, match=re.escape(reason)):
        checks.check_panorama_parts(header, payloads)


def test_robots_may_build_messages_from_numpy_values():
    """Strict types apply to the wire; a driver's numpy scalars still make messages."""
    pose = p.Pose(x=np.float32(1.5), y=np.float64(2.0), yaw=np.float32(0.25))
    assert p.parse_robot_text(p.encode_text(pose)) == pose
    frame = p.panorama_frame(
        np.int64(2), np.float32(1.0), 2.0, 0.0, b"c", b"d", [0.0], [1.0], width=8, height=2
    )
    assert p.decode_binary(frame)[0].index == 2


def test_a_png_with_rows_missing_says_how_much_image_data_it_holds():
    """Pillow decodes a complete zlib stream that ends after 3 of 4 rows without a word and
    zero-fills the last row; the check counts the rows."""
    header, payloads = upload(color=raw_png(16, 4, 8, 2, rows=bytes(49 * 3)))
    with pytest.raises(p.ProtocolError, match=re.escape("holds 147 bytes of the 196 its 16 x 4")):
        checks.check_panorama_images(header, payloads)


def test_an_interlaced_png_of_every_row_passes():
    """Adam7: seven passes, each row with its filter byte; Pillow reads it back the same."""
    rgb = np.random.default_rng(5).integers(0, 255, (4, 16, 3), dtype=np.uint8)
    passes = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4),
              (1, 0, 2, 2), (0, 1, 1, 2))  # fmt: skip
    rows = b"".join(
        b"\0" + row.tobytes()
        for c0, r0, dc, dr in passes
        for row in rgb[r0::dr, c0::dc]
        if row.size
    )
    interlaced = bytearray(raw_png(16, 4, 8, 2, rows=rows))
    interlaced[28] = 1  # the IHDR's interlace method, then its CRC again
    interlaced[29:33] = struct.pack(">I", zlib.crc32(bytes(interlaced[12:29])))
    header, payloads = upload(color=bytes(interlaced))
    checks.check_panorama_images(header, payloads)
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(bytes(interlaced)))), rgb)
