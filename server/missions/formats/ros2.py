"""The ROS 2 messages a mission's MCAP holds: their definitions (ros2msg, as `ros2 bag`
embeds them) and their CDR encoding.

The encoder is ours because large arrays must go in as bytes: a map's int8[] cells and a
cloud's uint8[] data are written with numpy, not value by value. Two independent readers
(mcap-ros2-support and rosbags) decode what it writes in tests/formats.
"""

from __future__ import annotations

import struct

import numpy as np

# Definitions of ROS 2 Humble/Jazzy (common_interfaces), without comments.
_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "nav_msgs/MapMetaData": (
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
        "uint32 height\ngeometry_msgs/Pose origin"
    ),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nMapMetaData info\nint8[] data",
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "sensor_msgs/PointField": (
        "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n"
        "uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\n"
        "string name\nuint32 offset\nuint8 datatype\nuint32 count"
    ),
    "sensor_msgs/PointCloud2": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense"
    ),
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n"
        "float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\n"
        "float32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities"
    ),
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data",
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
        "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
        "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\n"
        "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n"
        "string texture_resource\nsensor_msgs/CompressedImage texture\n"
        "UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n"
        "MeshFile mesh_file\nbool mesh_use_embedded_materials"
    ),
    "visualization_msgs/MarkerArray": "Marker[] markers",
}
_DEPENDS = {
    "std_msgs/Header": ["builtin_interfaces/Time"],
    "geometry_msgs/Pose": ["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    "geometry_msgs/PoseStamped": ["std_msgs/Header", "geometry_msgs/Pose"],
    "geometry_msgs/Transform": ["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    "geometry_msgs/TransformStamped": ["std_msgs/Header", "geometry_msgs/Transform"],
    "tf2_msgs/TFMessage": ["geometry_msgs/TransformStamped"],
    "nav_msgs/MapMetaData": ["builtin_interfaces/Time", "geometry_msgs/Pose"],
    "nav_msgs/OccupancyGrid": ["std_msgs/Header", "nav_msgs/MapMetaData"],
    "sensor_msgs/CompressedImage": ["std_msgs/Header"],
    "sensor_msgs/PointCloud2": ["std_msgs/Header", "sensor_msgs/PointField"],
    "sensor_msgs/LaserScan": ["std_msgs/Header"],
    "visualization_msgs/Marker": [
        "std_msgs/Header",
        "geometry_msgs/Pose",
        "geometry_msgs/Vector3",
        "std_msgs/ColorRGBA",
        "builtin_interfaces/Duration",
        "geometry_msgs/Point",
        "sensor_msgs/CompressedImage",
        "visualization_msgs/UVCoordinate",
        "visualization_msgs/MeshFile",
    ],
    "visualization_msgs/MarkerArray": ["visualization_msgs/Marker"],
}
RULE = "=" * 80


def _closure(name: str, seen: list[str]) -> list[str]:
    for dep in _DEPENDS.get(name, ()):
        if dep not in seen:
            seen.append(dep)
            _closure(dep, seen)
    return seen


def schema_name(name: str) -> str:
    """ "nav_msgs/OccupancyGrid" -> "nav_msgs/msg/OccupancyGrid", as ROS 2 bags name types."""
    package, message = name.split("/")
    return f"{package}/msg/{message}"


def message_definition(name: str) -> str:
    """The ros2msg text of a type with every type it uses ("MSG: pkg/Type" sections)."""
    parts = [_DEFS[name]]
    for dep in _closure(name, []):
        parts.append(f"{RULE}\nMSG: {dep}\n{_DEFS[dep]}")
    return "\n".join(parts) + "\n"


class CdrWriter:
    """Little-endian CDR (encapsulation 0x0001): each value aligned to its size, counted from
    after the 4-byte encapsulation header."""

    def __init__(self):
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def _align(self, size: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - 4) % size)

    def _pack(self, fmt: str, size: int, *values) -> None:
        self._align(size)
        self.buf += struct.pack(f"<{fmt}", *values)

    def u8(self, v: int) -> None:
        self.buf.append(v & 0xFF)

    def i32(self, v: int) -> None:
        self._pack("i", 4, v)

    def u32(self, v: int) -> None:
        self._pack("I", 4, v)

    def f32(self, *v: float) -> None:
        self._pack(f"{len(v)}f", 4, *v)

    def f64(self, *v: float) -> None:
        self._pack(f"{len(v)}d", 8, *v)

    def string(self, s: str) -> None:
        data = s.encode() + b"\x00"
        self.u32(len(data))
        self.buf += data

    def array(self, values: np.ndarray | bytes, dtype: str) -> None:
        """A sequence of primitives: its length, then the items (dtype '<f4', 'i1', 'u1')."""
        if isinstance(values, bytes | bytearray | memoryview):
            data, count = bytes(values), len(values)
        else:
            array = np.ascontiguousarray(values, dtype=dtype)
            data, count = array.tobytes(), array.size
        self.u32(count)
        if count:
            self._align(np.dtype(dtype).itemsize)
            self.buf += data

    def header(self, stamp_ns: int, frame_id: str) -> None:
        self.time(stamp_ns)
        self.string(frame_id)

    def time(self, stamp_ns: int) -> None:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        self.i32(sec)
        self.u32(nsec)

    def pose(self, xyz, quaternion_xyzw) -> None:
        self.f64(*map(float, xyz))
        self.f64(*map(float, quaternion_xyzw))

    def bytes(self) -> bytes:
        return bytes(self.buf)


def yaw_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by yaw about +z."""
    return (0.0, 0.0, float(np.sin(yaw_rad / 2)), float(np.cos(yaw_rad / 2)))


def occupancy_grid(stamp_ns: int, states: np.ndarray, geometry) -> bytes:
    """nav_msgs/OccupancyGrid of collapsed states (FREE 0 -> 0, OCCUPIED 1 -> 100, UNKNOWN
    -1 -> -1), row 0 at the origin (bottom), as map_server publishes."""
    cells = np.where(states == 1, np.int8(100), states).astype(np.int8)
    w = CdrWriter()
    w.header(stamp_ns, "map")
    w.time(stamp_ns)
    w.f32(geometry.resolution_m)
    w.u32(geometry.cols)
    w.u32(geometry.rows)
    w.pose((geometry.origin_x_m, geometry.origin_y_m, 0.0), (0.0, 0.0, 0.0, 1.0))
    w.array(cells.ravel(), "i1")
    return w.bytes()


def tf_message(stamp_ns: int, transforms: list[tuple[str, str, tuple, tuple]]) -> bytes:
    """tf2_msgs/TFMessage of (parent, child, translation xyz, rotation xyzw) transforms."""
    w = CdrWriter()
    w.u32(len(transforms))
    for parent, child, xyz, quaternion in transforms:
        w.header(stamp_ns, parent)
        w.string(child)
        w.pose(xyz, quaternion)
    return w.bytes()


def pose_stamped(stamp_ns: int, frame_id: str, xyz, quaternion) -> bytes:
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.pose(xyz, quaternion)
    return w.bytes()


def compressed_image(stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> bytes:
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.string(fmt)
    w.array(data, "u1")
    return w.bytes()


POINT_STEP = 16
"""x, y, z float32 and rgb: a float32 holding 0x00RRGGBB (the PCL and RViz convention)."""


def point_cloud(stamp_ns: int, frame_id: str, points: np.ndarray, colors: np.ndarray) -> bytes:
    """sensor_msgs/PointCloud2, unordered (height 1): points float32 (n, 3), colours uint8
    (n, 3)."""
    n = len(points)
    block = np.empty((n, 4), dtype="<f4")
    block[:, :3] = points
    rgb = (colors[:, 0].astype(np.uint32) << 16) | (colors[:, 1].astype(np.uint32) << 8)
    block[:, 3] = (rgb | colors[:, 2].astype(np.uint32)).astype("<u4").view("<f4")
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.u32(1)
    w.u32(n)
    w.u32(4)
    for k, name in enumerate(("x", "y", "z", "rgb")):
        w.string(name)
        w.u32(4 * k)
        w.u8(7)  # FLOAT32
        w.u32(1)
    w.u8(0)  # is_bigendian
    w.u32(POINT_STEP)
    w.u32(POINT_STEP * n)
    w.array(block.tobytes(), "u1")
    w.u8(1)  # is_dense: no NaN points
    return w.bytes()


def laser_scan(
    stamp_ns: int, frame_id: str, angle_min: float, increment: float, ranges, range_max: float
) -> bytes:
    ranges = np.asarray(ranges, dtype="<f4")
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.f32(angle_min, angle_min + increment * (len(ranges) - 1), increment, 0.0, 0.0)
    w.f32(0.0, range_max)
    w.array(ranges, "<f4")
    w.array(np.zeros(0, "<f4"), "<f4")
    return w.bytes()


MARKER_SPHERE, MARKER_TEXT, MARKER_DELETEALL = 2, 9, 3


def marker_array(stamp_ns: int, markers: list[dict]) -> bytes:
    """visualization_msgs/MarkerArray; each marker {"ns", "id", "type", "action"?, "xyz",
    "scale", "rgba", "text"?} in the map frame."""
    w = CdrWriter()
    w.u32(len(markers))
    for m in markers:
        w.header(stamp_ns, "map")
        w.string(m["ns"])
        w.i32(m.get("id", 0))
        w.i32(m.get("type", MARKER_SPHERE))
        w.i32(m.get("action", 0))
        w.pose(m.get("xyz", (0.0, 0.0, 0.0)), (0.0, 0.0, 0.0, 1.0))
        w.f64(*m.get("scale", (0.0, 0.0, 0.0)))
        w.f32(*m.get("rgba", (0.0, 0.0, 0.0, 0.0)))
        w.time(0)  # lifetime 0: until replaced
        w.u8(0)  # frame_locked
        w.u32(0)  # points
        w.u32(0)  # colors
        w.string("")  # texture_resource
        w.header(0, "")  # texture: an empty CompressedImage
        w.string("")
        w.u32(0)
        w.u32(0)  # uv_coordinates
        w.string(m.get("text", ""))
        w.string("")  # mesh_resource
        w.string("")  # mesh_file
        w.u32(0)
        w.u8(0)  # mesh_use_embedded_materials
    return w.bytes()
