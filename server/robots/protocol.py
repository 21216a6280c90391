"""The robot WebSocket protocol (docs/protocol.md): typed, versioned messages and binary frames.

Text frames carry one JSON message with a `type`. Binary frames (panorama uploads, patches)
are MAGIC, a uint32 little-endian header length, a JSON header (a message below, whose
`parts` give each payload's name and length) and the payloads back to back. The server and
the robot client both import this module; nothing else defines the wire format.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

PROTOCOL_VERSION = 1
SUPPORTED_VERSIONS = frozenset({1})
BINARY_MAGIC = b"VNT1"
_LENGTH = struct.Struct("<I")
MAX_HEADER_BYTES = 64 * 1024

# Close codes. 1012 (service restart) asks the robot to reconnect with the same token.
CLOSE_NORMAL = 1000
CLOSE_TOO_BIG = 1009
CLOSE_RECONNECT = 1012
CLOSE_BAD_TOKEN = 4001
CLOSE_BAD_VERSION = 4002
CLOSE_PROTOCOL_ERROR = 4003
CLOSE_REPLACED = 4004
CLOSE_UNAUTHORIZED = 4401
"""The server has an API key and the robot's connection did not carry it (every socket of
the server closes so)."""
RECONNECT_CODES = frozenset({CLOSE_RECONNECT, 1001, 1006, 1011})

# Bounds on what a robot may send (docs/protocol.md, Validation). Each keeps a value inside
# what the server stores and computes with, far beyond what a real robot reports.
MAX_INDEX = 1_000_000
"""Panorama indexes: far more than any mission's budget, well inside a 32-bit column."""
MAX_SEQ = 2**31 - 1
"""Heartbeat sequence numbers: 68 years at one a second."""
MAX_ANGLE_RAD = 4 * math.pi
"""Yaws and beam angles: two turns either way, room for any unwrapped yaw + beam angle."""
MAX_Z_M = 65.535
"""z_max_m: the reach of the depth PNG's millimetres."""
MAX_PANORAMA_PIXELS = 16384 * 4096
"""Width x height (16384 px wide up to a 75 degree vertical field of view; the paper's
8229 x 1085 px is an eighth of it): it bounds what a PNG may decode to, 200 MB at most."""
MAX_BEAMS = 16384
"""How far outside its map a robot may report itself (localisation drift, a doorway)."""


class ProtocolError(ValueError):
    """A message that does not follow the protocol: refused with an `error` message.

    After hello the connection stays open (the robot may send the message again, fixed);
    before it, the stream is unusable and the server closes with 4003.
    """


class _Message(BaseModel):
    """Every float finite; from the wire (_parse) types are strict: no "1.5" or true for 1.5."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


AngleRad = Annotated[float, Field(ge=-MAX_ANGLE_RAD, le=MAX_ANGLE_RAD)]


# Robot -> server ---------------------------------------------------------------------------


class Hello(_Message):
    """First message of every connection."""

    type: Literal["hello"] = "hello"
    protocol: int = Field(ge=0, le=65535)
    """The robot's protocol version; the server closes with 4002 if it does not speak it."""
    token: str = Field(min_length=8, max_length=200)
    """The per-mission robot token (shown once at mission creation; stored hashed)."""
    software: str = Field("", max_length=200)


class Pose(_Message):
    """Where the robot is, map frame (m, rad); sent while driving, a few per second at most.

    The server also refuses a pose more than POSE_MARGIN_M outside the mission's map
    (check_pose_in_map: the bounds are the mission's, not the protocol's).
    """

    type: Literal["pose"] = "pose"
    x: float
    y: float
    yaw: AngleRad


class Heartbeat(_Message):
    """Keep-alive, both directions; the server echoes the robot's seq."""

    type: Literal["heartbeat"] = "heartbeat"
    seq: int = Field(0, ge=0, le=MAX_SEQ)


class GoalFailed(_Message):
    """The robot could not reach its goal (its navigation rejected or aborted it); the
    server releases the goal and plans again, keeping that goal from this robot a while."""

    type: Literal["goal_failed"] = "goal_failed"
    goal_id: int = Field(ge=0, le=MAX_SEQ)
    """The `goal` message's goal_id; a failure of an older goal is ignored."""
    reason: str = Field("", max_length=500)
    """Why, in the robot's words (e.g. "Nav2 aborted the goal (3.10, 1.20)")."""


class Part(_Message):
    """One payload of a binary frame."""

    name: str = Field(min_length=1, max_length=32)
    bytes: int = Field(ge=0, le=2**31 - 1)


ScanEncoding = Literal["f32", "u16mm"]
"""A scan part's layout. "f32": float32 LE (2, K), the beam angles (map frame, rad) then the
ranges (m), 8 bytes a beam. "u16mm": float32 LE first angle and angle step (rad), then K
uint16 LE ranges in millimetres, 2 bytes a beam (a 1440-beam scan in 2.9 KB): evenly
spaced beams, as a laser or a camera row gives them."""
NO_READING_MM = 0
"""u16mm: no usable reading (NaN)."""
NO_RETURN_MM = 65535
"""u16mm: nothing within z_max_m (+inf)."""


class PanoramaUpload(_Message):
    """Binary frame: a stitched panorama (colour PNG, depth PNG) and its planning scan.

    Parts, in order: `color` (8-bit RGB PNG), `depth` (16-bit PNG, mm), `scan` (the planning
    scan, its layout named by scan_encoding: encode_scan). check_panorama_parts and
    check_panorama_images hold the parts to this header.
    """

    type: Literal["panorama"] = "panorama"
    index: int = Field(ge=0, le=MAX_INDEX)
    """The robot's panorama counter; a re-sent index is acknowledged again, not stored twice."""
    x: float
    y: float
    yaw: AngleRad
    width: int = Field(gt=0, le=16384)
    height: int = Field(gt=0, le=8192)
    vertical_fov_deg: float = Field(45.0, gt=0, le=180)
    camera_height_m: float = Field(0.5, ge=0, le=10)
    z_max_m: float = Field(4.5, gt=0, le=MAX_Z_M)
    scan_encoding: ScanEncoding = "f32"
    parts: tuple[Part, ...] = Field(max_length=8)

    @model_validator(mode="after")
    def _bounded_pixels(self) -> PanoramaUpload:
        if self.width * self.height > MAX_PANORAMA_PIXELS:
            raise ValueError(
                f"{self.width} x {self.height} px is more than {MAX_PANORAMA_PIXELS} pixels"
            )
        return self


# Server -> robot ---------------------------------------------------------------------------


class Welcome(_Message):
    """Reply to hello: who the robot is and where the server believes it is."""

    type: Literal["welcome"] = "welcome"
    protocol: int = PROTOCOL_VERSION
    mission: int
    robot: str
    robot_index: int
    world: str
    pose: tuple[float, float, float]
    """(x, y, yaw): the start, or the last acknowledged capture after a reconnect."""
    next_index: int
    """The index the robot's next panorama upload must carry."""
    panorama_width: int
    heartbeat_seconds: float
    max_message_bytes: int


class Goal(_Message):
    """Drive along `path` (metres, map frame) to (x, y), then capture a panorama."""

    type: Literal["goal"] = "goal"
    goal_id: int
    x: float
    y: float
    path: tuple[tuple[float, float], ...]


class Ack(_Message):
    """The panorama is committed to the database (sent only after the commit)."""

    type: Literal["ack"] = "ack"
    index: int
    panorama_id: int


class Hold(_Message):
    """Stop where you are and wait for a goal (mission paused, or nothing worth visiting)."""

    type: Literal["hold"] = "hold"
    reason: str
    """Why, e.g. "mission paused" or the planner's stop reason with its numbers."""


class TeammateGoal(_Message):
    """A teammate's active goal (None: released); planners exclude candidates near it."""

    type: Literal["teammate_goal"] = "teammate_goal"
    robot: str
    """The teammate's name."""
    goal: tuple[float, float] | None
    """(x, y) metres, map frame; None when the teammate has no goal any more."""


class PatchHeader(_Message):
    """Binary frame: a teammate's map patch (server.explore.patches bytes) in part `patch`."""

    type: Literal["patch"] = "patch"
    robot: str
    """The teammate whose panorama made the patch."""
    index: int
    """That panorama's index on the teammate."""
    parts: tuple[Part, ...]


class Stop(_Message):
    """The mission is over for this robot; it closes the connection (code 1000)."""

    type: Literal["stop"] = "stop"
    reason: str
    """Why the mission ended, e.g. "panorama budget reached" or "operator stop"."""


class Error(_Message):
    """A refused message and why; nothing of it was kept. After hello the link stays open."""

    type: Literal["error"] = "error"
    message: str
    """What was wrong, naming the field or part."""


RobotMessage = Annotated[Hello | Pose | Heartbeat | GoalFailed, Field(discriminator="type")]
ServerMessage = Annotated[
    Welcome | Goal | Ack | Hold | TeammateGoal | Stop | Heartbeat | Error,
    Field(discriminator="type"),
]
_robot_text = TypeAdapter(RobotMessage)
_server_text = TypeAdapter(ServerMessage)
_BINARY_HEADERS = {"panorama": TypeAdapter(PanoramaUpload), "patch": TypeAdapter(PatchHeader)}


def encode_text(message: _Message) -> str:
    return message.model_dump_json()


def _parse(adapter: TypeAdapter, text: str | bytes, what: str = "message"):
    try:
        return adapter.validate_json(text, strict=True)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        detail = f"{where}: {first['msg']}" if where else first["msg"]
        raise ProtocolError(f"bad {what} ({detail})") from None


def parse_robot_text(text: str | bytes) -> Hello | Pose | Heartbeat | GoalFailed:
    return _parse(_robot_text, text)


def parse_server_text(text: str | bytes):
    return _parse(_server_text, text)


def encode_binary(header: PanoramaUpload | PatchHeader, payloads: dict[str, bytes]) -> bytes:
    """MAGIC, header length, header JSON, then the payloads in the header's part order."""
    names = [p.name for p in header.parts]
    if sorted(names) != sorted(payloads) or any(
        len(payloads[p.name]) != p.bytes for p in header.parts
    ):
        raise ProtocolError("binary frame parts do not match the payloads")
    head = header.model_dump_json().encode()
    return b"".join([BINARY_MAGIC, _LENGTH.pack(len(head)), head, *(payloads[n] for n in names)])


def decode_binary(data: bytes) -> tuple[PanoramaUpload | PatchHeader, dict[str, bytes]]:
    """Inverse of encode_binary; raises ProtocolError on anything malformed."""
    if len(data) < 8 or data[:4] != BINARY_MAGIC:
        raise ProtocolError("binary frame without the VNT1 magic")
    (length,) = _LENGTH.unpack_from(data, 4)
    if length > MAX_HEADER_BYTES or 8 + length > len(data):
        raise ProtocolError(f"binary frame header of {length} bytes does not fit")
    raw = data[8 : 8 + length]
    try:
        fields = json.loads(raw)
    except (ValueError, RecursionError):
        fields = None
    if not isinstance(fields, dict):
        raise ProtocolError("binary frame header is not a JSON object")
    kind = fields.get("type")
    model = _BINARY_HEADERS.get(kind) if isinstance(kind, str) else None
    if model is None:
        raise ProtocolError(f"unknown binary frame type {str(kind)[:40]!r}")
    header = _parse(model, raw, f"{kind} header")
    names = [p.name for p in header.parts]
    if len(set(names)) != len(names):
        raise ProtocolError(f"binary frame names a part twice ({', '.join(names)})")
    offset = 8 + length
    payloads = {}
    for part in header.parts:
        payloads[part.name] = data[offset : offset + part.bytes]
        offset += part.bytes
    if offset != len(data):
        raise ProtocolError(f"binary frame is {len(data)} bytes, its parts say {offset}")
    return header, payloads


def panorama_frame(
    index: int,
    x: float,
    y: float,
    yaw: float,
    color_png: bytes,
    depth_png: bytes,
    angles_rad: np.ndarray,
    ranges_m: np.ndarray,
    *,
    width: int,
    height: int,
    vertical_fov_deg: float = 45.0,
    camera_height_m: float = 0.5,
    z_max_m: float = 4.5,
    scan_encoding: ScanEncoding = "u16mm",
) -> bytes:
    """A complete panorama upload frame."""
    scan = encode_scan(angles_rad, ranges_m, scan_encoding)
    payloads = {"color": color_png, "depth": depth_png, "scan": scan}
    header = PanoramaUpload(
        index=index,
        x=x,
        y=y,
        yaw=yaw,
        width=width,
        height=height,
        vertical_fov_deg=vertical_fov_deg,
        camera_height_m=camera_height_m,
        z_max_m=z_max_m,
        scan_encoding=scan_encoding,
        parts=tuple(Part(name=k, bytes=len(v)) for k, v in payloads.items()),
    )
    return encode_binary(header, payloads)


def encode_scan(angles_rad: np.ndarray, ranges_m: np.ndarray, encoding: str = "f32") -> bytes:
    """A scan part in `encoding` (ScanEncoding). u16mm needs evenly spaced angles and rounds
    ranges to the millimetre (NaN: NO_READING_MM, +inf: NO_RETURN_MM)."""
    a = np.asarray(angles_rad, dtype=np.float64).ravel()
    r = np.asarray(ranges_m, dtype=np.float64).ravel()
    if a.shape != r.shape:
        raise ProtocolError("scan angles and ranges differ in length")
    if encoding == "f32":
        return np.stack([a, r]).astype("<f4").tobytes()
    if encoding != "u16mm":
        raise ProtocolError(f"unknown scan encoding {encoding!r}")
    first, step = _even_spacing(a)
    mm = np.full(len(r), NO_READING_MM, dtype="<u2")
    finite = np.isfinite(r)
    mm[finite] = np.clip(np.rint(r[finite] * 1000.0), NO_READING_MM + 1, NO_RETURN_MM - 1)
    mm[np.isposinf(r)] = NO_RETURN_MM
    return np.array([first, step], dtype="<f4").tobytes() + mm.tobytes()


def _even_spacing(angles: np.ndarray) -> tuple[float, float]:
    """(first angle, step) of evenly spaced angles; ProtocolError if they are not."""
    if len(angles) == 0:
        raise ProtocolError("a scan needs at least one beam")
    step = float(angles[-1] - angles[0]) / (len(angles) - 1) if len(angles) > 1 else 0.0
    off = np.abs(u16_angles(float(angles[0]), step, len(angles)) - angles).max()
    if not off <= 1e-5:
        raise ProtocolError(f"u16mm needs evenly spaced beam angles (one is {off:.2g} rad off)")
    return float(angles[0]), step


def u16_angles(first: float, step: float, count: int) -> np.ndarray:
    """The beam angles a u16mm scan's first angle and step (as float32, sent) stand for."""
    return float(np.float32(first)) + np.arange(count) * float(np.float32(step))


def decode_scan(
    data: bytes, max_beams: int = MAX_BEAMS, z_max_m: float | None = None, encoding: str = "f32"
) -> tuple[np.ndarray, np.ndarray]:
    """(angles_rad, ranges_m) float64 (K,) from a scan part; raises ProtocolError if invalid.

    Angles are finite, within MAX_ANGLE_RAD. Ranges are NaN (no reading), +inf (nothing
    within z_max_m: free up to it, the simulated sensor's convention) or 0..z_max_m, compared
    as sent (float32, or whole millimetres), so a range of exactly z_max_m survives the
    rounding. Either layout decodes to float32 values, the layout the server stores.
    """
    if encoding == "u16mm":
        angles, ranges = _decode_u16(data, max_beams, z_max_m)
    elif encoding == "f32":
        if len(data) % 8 or not 0 < len(data) // 8 <= max_beams:
            raise ProtocolError(f"scan part of {len(data)} bytes is not 1..{max_beams} beams")
        scan = np.frombuffer(data, dtype="<f4").reshape(2, -1).astype(np.float64)
        angles, ranges = scan[0], scan[1]
        _check_ranges(ranges, None if z_max_m is None else float(np.float32(z_max_m)), z_max_m)
    else:
        raise ProtocolError(f"unknown scan encoding {encoding!r}")
    if not np.all(np.isfinite(angles)):
        raise ProtocolError("scan angles must be finite")
    if np.any(np.abs(angles) > MAX_ANGLE_RAD):
        raise ProtocolError(f"scan angles must lie within +-{MAX_ANGLE_RAD:.3f} rad")
    return angles, ranges


def _check_ranges(sent: np.ndarray, limit, z_max_m: float | None) -> None:
    """Ranges as sent (m, or mm against a limit in mm) are >= 0 and within the limit."""
    if np.any(sent < 0):
        raise ProtocolError("scan ranges must be >= 0 (NaN: no reading, +inf: no return)")
    if limit is not None:
        beyond = np.isfinite(sent) & (sent > limit)
        if np.any(beyond):
            scale = 1000.0 if sent.dtype.kind == "u" else 1.0
            raise ProtocolError(
                f"scan range {sent[beyond].max() / scale:.3f} m is beyond z_max_m = {z_max_m:g} m"
            )


def _decode_u16(data: bytes, max_beams: int, z_max_m: float | None):
    count = (len(data) - 8) // 2
    if len(data) < 10 or len(data) % 2 or count > max_beams:
        raise ProtocolError(
            f"u16mm scan part of {len(data)} bytes is not 8 bytes and 1..{max_beams} beams"
        )
    first, step = np.frombuffer(data[:8], dtype="<f4").astype(np.float64)
    if not (np.isfinite(first) and np.isfinite(step)):
        raise ProtocolError("scan angles must be finite")
    mm = np.frombuffer(data[8:], dtype="<u2")
    measured = mm[(mm != NO_READING_MM) & (mm != NO_RETURN_MM)]
    _check_ranges(measured, None if z_max_m is None else round(z_max_m * 1000.0), z_max_m)
    ranges = (mm / 1000.0).astype(np.float32).astype(np.float64)
    ranges[mm == NO_READING_MM] = np.nan
    ranges[mm == NO_RETURN_MM] = np.inf
    angles = u16_angles(first, step, count).astype(np.float32).astype(np.float64)
    return angles, ranges


def as_sent(angles_rad: np.ndarray, ranges_m: np.ndarray, encoding: str = "u16mm"):
    """A scan as the server stores it once sent in `encoding`, so a simulated mission
    inserts exactly what a live one stores."""
    return decode_scan(encode_scan(angles_rad, ranges_m, encoding), encoding=encoding)
