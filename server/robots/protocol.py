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


class PanoramaUpload(_Message):
    """Binary frame: a stitched panorama (colour PNG, depth PNG) and its planning scan.

    Parts, in order: `color` (8-bit RGB PNG), `depth` (16-bit PNG, mm), `scan` (float32 LE
    (2, K): beam angles in the map frame, rad, then ranges, m, NaN = no reading, +inf =
    nothing within z_max_m). check_panorama_parts and check_panorama_images hold the parts
    to this header.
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
) -> bytes:
    """A complete panorama upload frame."""
    scan = encode_scan(angles_rad, ranges_m)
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
        parts=tuple(Part(name=k, bytes=len(v)) for k, v in payloads.items()),
    )
    return encode_binary(header, payloads)


def encode_scan(angles_rad: np.ndarray, ranges_m: np.ndarray) -> bytes:
    a = np.asarray(angles_rad, dtype="<f4").ravel()
    r = np.asarray(ranges_m, dtype="<f4").ravel()
    if a.shape != r.shape:
        raise ProtocolError("scan angles and ranges differ in length")
    return np.stack([a, r]).tobytes()


def decode_scan(
    data: bytes, max_beams: int = MAX_BEAMS, z_max_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(angles_rad, ranges_m) float64 (K,) from a scan part; raises ProtocolError if invalid.

    Angles are finite, within MAX_ANGLE_RAD. Ranges are NaN (no reading), +inf (nothing
    within z_max_m: free up to it, the simulated sensor's convention) or 0..z_max_m, compared
    in float32 as sent, so a range of exactly z_max_m survives the rounding.
    """
    if len(data) % 8 or not 0 < len(data) // 8 <= max_beams:
        raise ProtocolError(f"scan part of {len(data)} bytes is not 1..{max_beams} beams")
    scan = np.frombuffer(data, dtype="<f4").reshape(2, -1).astype(np.float64)
    angles, ranges = scan[0], scan[1]
    if not np.all(np.isfinite(angles)):
        raise ProtocolError("scan angles must be finite")
    if np.any(np.abs(angles) > MAX_ANGLE_RAD):
        raise ProtocolError(f"scan angles must lie within +-{MAX_ANGLE_RAD:.3f} rad")
    if np.any(ranges < 0):
        raise ProtocolError("scan ranges must be >= 0 (NaN: no reading, +inf: no return)")
    if z_max_m is not None:
        beyond = np.isfinite(ranges) & (ranges > float(np.float32(z_max_m)))
        if np.any(beyond):
            raise ProtocolError(
                f"scan range {ranges[beyond].max():.3f} m is beyond z_max_m = {z_max_m:g} m"
            )
    return angles, ranges
