"""What the robot's topics say: its pose in the map frame, and camera frames as numpy arrays.

Pose: geometry_msgs/PoseWithCovarianceStamped (AMCL's /amcl_pose, in the map frame) or
tf2_msgs/TFMessage, chaining map -> odom -> base. Images: sensor_msgs/Image colour (rgb8,
bgr8, rgba8, bgra8, mono8) and depth (16UC1 millimetres, 32FC1 metres), with CameraInfo's K.
A message in another frame or encoding is refused with a PoseError or ImageError that says
which, so the adapter can report it and wait.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from server.robots.ros2 import interfaces as ri


class PoseError(RuntimeError):
    """No usable pose: none yet, too old, or in the wrong frame."""


class ImageError(ValueError):
    """An Image or CameraInfo the adapter cannot use."""


def _frame(name: str) -> str:
    return name.lstrip("/")


def compose(a, b):
    """(x, y, yaw) of b expressed in a's parent: a * b in SE(2)."""
    ax, ay, ayaw = a
    bx, by, byaw = b
    c, s = math.cos(ayaw), math.sin(ayaw)
    return (ax + c * bx - s * by, ay + s * bx + c * by, math.remainder(ayaw + byaw, math.tau))


class PoseTracker:
    """The robot's latest map-frame pose from the payloads of its pose topic (thread-safe)."""

    def __init__(self, source: str, map_frame: str, odom_frame: str, base_frame: str):
        self.source = source
        self.map_frame, self.odom_frame = _frame(map_frame), _frame(odom_frame)
        self.base_frame = _frame(base_frame)
        self._lock = threading.Lock()
        self._pose: tuple[float, float, float] | None = None
        self._at_s = 0.0
        self._edges: dict[tuple[str, str], tuple[float, float, float]] = {}
        self.problem: str | None = None
        """Why the last message was not used (a wrong frame), for the adapter's message."""

    def feed(self, payload: bytes) -> None:
        if self.source == "amcl_pose":
            self._feed_amcl(payload)
        else:
            self._feed_tf(payload)

    def _feed_amcl(self, payload: bytes) -> None:
        msg = ri.decode(payload, ri.POSE_WITH_COVARIANCE)
        frame = _frame(msg.header.frame_id)
        if frame != self.map_frame:
            self.problem = f"the pose is in frame '{frame}', not the map frame '{self.map_frame}'"
            return
        p = msg.pose.pose
        self._set((p.position.x, p.position.y, ri.yaw_of(p.orientation)))

    def _feed_tf(self, payload: bytes) -> None:
        msg = ri.decode(payload, ri.TF_MESSAGE)
        with self._lock:
            for t in msg.transforms:
                tr = t.transform
                edge = (_frame(t.header.frame_id), _frame(t.child_frame_id))
                self._edges[edge] = (tr.translation.x, tr.translation.y, ri.yaw_of(tr.rotation))
            map_odom = self._edges.get((self.map_frame, self.odom_frame))
            odom_base = self._edges.get((self.odom_frame, self.base_frame))
            direct = self._edges.get((self.map_frame, self.base_frame))
            known = sorted(f"{p} -> {c}" for p, c in self._edges)
        if direct is not None:
            self._set(direct)
        elif map_odom is not None and odom_base is not None:
            self._set(compose(map_odom, odom_base))
        else:
            self.problem = (
                f"/tf has no {self.map_frame} -> {self.odom_frame} -> {self.base_frame} chain "
                f"(it has {', '.join(known) or 'nothing'})"
            )

    def _set(self, pose) -> None:
        with self._lock:
            self._pose = tuple(float(v) for v in pose)
            self._at_s = time.monotonic()
            self.problem = None

    def pose(self, max_age_s: float) -> tuple[float, float, float]:
        """(x, y, yaw) map frame; PoseError when there is none newer than max_age_s."""
        with self._lock:
            pose, at_s, problem = self._pose, self._at_s, self.problem
        if problem is not None:
            raise PoseError(problem)
        if pose is None:
            raise PoseError("no pose received yet")
        age = time.monotonic() - at_s
        if age > max_age_s:
            raise PoseError(f"the last pose is {age:.1f} s old")
        return pose


def color_array(msg) -> np.ndarray:
    """uint8 (H, W, 3) RGB of a sensor_msgs/Image."""
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
    n = channels.get(msg.encoding)
    if n is None:
        raise ImageError(f"colour encoding {msg.encoding!r} is not one of {', '.join(channels)}")
    rows = _rows(msg, n)
    if msg.encoding.startswith("bgr"):
        rows = rows[..., [2, 1, 0]]
    elif msg.encoding == "mono8":
        rows = np.repeat(rows, 3, axis=2)
    return np.ascontiguousarray(rows[..., :3])


def depth_array(msg) -> np.ndarray:
    """float32 (H, W) z-depth in metres of a sensor_msgs/Image; 0 = no return."""
    if msg.encoding == "16UC1":
        depth = _rows(msg, 1, np.uint16)[..., 0].astype(np.float32) / 1000.0
    elif msg.encoding == "32FC1":
        depth = _rows(msg, 1, np.float32)[..., 0].astype(np.float32)
        depth[~np.isfinite(depth)] = 0.0
    else:
        raise ImageError(f"depth encoding {msg.encoding!r} is not 16UC1 (mm) or 32FC1 (m)")
    return np.ascontiguousarray(depth)


def _rows(msg, channels: int, dtype=np.uint8) -> np.ndarray:
    item = np.dtype(dtype).itemsize
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if h < 1 or w < 1 or step < w * channels * item or len(data) < h * step:
        raise ImageError(f"{msg.encoding} image {w} x {h}, step {step}: {len(data)} bytes")
    order = ">" if msg.is_bigendian else "<"
    rows = data[: h * step].reshape(h, step)[:, : w * channels * item]
    return rows.copy().view(np.dtype(dtype).newbyteorder(order)).reshape(h, w, channels)


def intrinsics(info) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) in pixels from a sensor_msgs/CameraInfo."""
    k = [float(v) for v in info.k]
    if len(k) != 9 or k[0] <= 0 or k[4] <= 0:
        raise ImageError(f"CameraInfo K {k} has no focal lengths (is the camera calibrated?)")
    return k[0], k[4], k[2], k[5]


def image_msg(array: np.ndarray, encoding: str, frame_id: str, t_s: float):
    """A sensor_msgs/Image of a (H, W, 3) uint8 or (H, W) uint16/float32 array."""
    array = np.ascontiguousarray(array)
    h, w = array.shape[:2]
    return ri.make(
        ri.IMAGE,
        header=ri.header(frame_id, t_s),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=array.nbytes // h,
        data=np.frombuffer(array.astype(array.dtype.newbyteorder("<")).tobytes(), np.uint8),
    )
