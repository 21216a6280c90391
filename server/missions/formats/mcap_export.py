"""A mission as a ROS 2 bag in MCAP (docs/formats.md): the map after each panorama, robot
frames, goals, panoramas, clouds, scans and candidate goals, schemas embedded.

Time 0 is the mission's start; a message's log and header time is the simulated second of
the event it records (a panorama's `t`, a decision's panorama). Topics that name a robot
use its ROS name (`ros_name`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from typing import BinaryIO

import numpy as np
from mcap.writer import CompressionType, Writer

from server import __version__
from server.missions.formats import ros2
from server.missions.formats.camera import projection_note
from server.missions.formats.source import MissionRecord, horizon_scan, panorama_cloud

VOXEL_M = 0.05
TYPES = {
    "map": "nav_msgs/OccupancyGrid",
    "tf": "tf2_msgs/TFMessage",
    "goal_pose": "geometry_msgs/PoseStamped",
    "color": "sensor_msgs/CompressedImage",
    "depth": "sensor_msgs/CompressedImage",
    "points": "sensor_msgs/PointCloud2",
    "candidates": "visualization_msgs/MarkerArray",
    "scan": "sensor_msgs/LaserScan",
}


def ros_name(robot: str) -> str:
    """A robot's name as a ROS name token: letters, digits, '_', starting with a letter."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", robot)
    return name if name[:1].isalpha() else f"robot_{name}"


def topic_of(kind: str, robot: str | None = None) -> str:
    """The topic of a message kind (`TYPES`), per robot where it names one."""
    if kind in ("map", "tf", "candidates"):
        return f"/{kind}"
    ns = ros_name(robot or "")
    return {
        "goal_pose": f"/{ns}/goal_pose",
        "color": f"/{ns}/panorama/color/compressed",
        "depth": f"/{ns}/panorama/depth/compressed",
        "points": f"/{ns}/panorama/points",
        "scan": f"/{ns}/scan",
    }[kind]


def _ns(seconds: float) -> int:
    return max(0, round(seconds * 1e9))


class _Bag:
    """The MCAP writer with a channel per topic, registered when first used."""

    def __init__(self, out: BinaryIO):
        self.writer = Writer(out, chunk_size=4 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library=f"vantage {__version__}")
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def write(self, topic: str, type_name: str, stamp_ns: int, data: bytes) -> None:
        if topic not in self.channels:
            if type_name not in self.schemas:
                self.schemas[type_name] = self.writer.register_schema(
                    name=ros2.schema_name(type_name),
                    encoding="ros2msg",
                    data=ros2.message_definition(type_name).encode(),
                )
            self.channels[topic] = self.writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self.schemas[type_name]
            )
        sequence = self.counts.get(topic, 0)
        self.writer.add_message(self.channels[topic], stamp_ns, data, stamp_ns, sequence)
        self.counts[topic] = sequence + 1


def write_mcap(record: MissionRecord, out: BinaryIO, voxel_m: float = VOXEL_M) -> dict:
    """Write the mission's bag to a binary stream; returns {topic: message count}."""
    bag = _Bag(out)
    bag.writer.add_metadata(
        "vantage",
        {
            "mission": record.name,
            "world": record.world,
            "planner": record.planner,
            "time_base": (
                "seconds since the mission's start: a `vantage explore` run's simulated "
                "clock, a stored mission's server clock (docs/server.md)"
            ),
            "projection": projection_note(),
        },
    )
    starts = [
        ("map", f"{ros_name(r.name)}/base_link", (*r.start_xy, 0.0), (0.0, 0.0, 0.0, 1.0))
        for r in record.robots
    ]
    if starts:
        bag.write("/tf", TYPES["tf"], 0, ros2.tf_message(0, starts))
    maps = _Peek(record.maps())
    goals = _Peek(iter(record.goals))
    for p in record.panoramas:
        _flush_goals(bag, goals, p.t, strict=True)
        _write_panorama(bag, p, voxel_m)
        while maps.next_t is not None and maps.next_t <= p.t:
            t, states = maps.pop()
            bag.write(
                "/map", TYPES["map"], _ns(t), ros2.occupancy_grid(_ns(t), states, record.geometry)
            )
        _flush_goals(bag, goals, p.t, strict=False)
    for t, states in maps.rest():
        bag.write(
            "/map", TYPES["map"], _ns(t), ros2.occupancy_grid(_ns(t), states, record.geometry)
        )
    _flush_goals(bag, goals, math.inf, strict=False)
    bag.writer.finish()
    return dict(sorted(bag.counts.items()))


def _write_map(bag: _Bag, t: float, states: np.ndarray, geometry) -> None:
    bag.write("/map", TYPES["map"], _ns(t), ros2.occupancy_grid(_ns(t), states, geometry))


class _Peek:
    """An iterator of timed items ((t, ...) tuples or records with .t) with a look-ahead."""

    def __init__(self, items: Iterator):
        self.items = items
        self.head = next(items, None)

    @property
    def next_t(self) -> float | None:
        if self.head is None:
            return None
        return self.head[0] if isinstance(self.head, tuple) else self.head.t

    def pop(self):
        item, self.head = self.head, next(self.items, None)
        return item

    def rest(self) -> Iterator:
        while self.head is not None:
            yield self.pop()


def _flush_goals(bag: _Bag, goals: _Peek, t: float, strict: bool) -> None:
    """Write the decisions made before t (strict) or by t."""
    while goals.next_t is not None and (goals.next_t < t or (not strict and goals.next_t <= t)):
        _write_goal(bag, goals.pop())


def _write_goal(bag: _Bag, goal) -> None:
    stamp = _ns(goal.t)
    ns = ros_name(goal.robot)
    if goal.goal_xy is not None:
        data = ros2.pose_stamped(stamp, "map", (*goal.goal_xy, 0.0), (0.0, 0.0, 0.0, 1.0))
        bag.write(topic_of("goal_pose", goal.robot), TYPES["goal_pose"], stamp, data)
    if not goal.candidates:
        return
    markers = [{"ns": f"{ns}/candidates", "type": ros2.MARKER_DELETEALL, "action": 3}]
    best = max(c["reward"] for c in goal.candidates) or 1.0
    for k, c in enumerate(goal.candidates):
        share = max(0.0, min(1.0, c["reward"] / best))
        xyz = (c["x"], c["y"], 0.05)
        markers.append(
            {
                "ns": f"{ns}/candidates",
                "id": 2 * k,
                "xyz": xyz,
                "scale": (0.15, 0.15, 0.15),
                "rgba": (1.0 - share, share, 0.2, 0.9),
            }
        )
        markers.append(
            {
                "ns": f"{ns}/candidates",
                "id": 2 * k + 1,
                "type": ros2.MARKER_TEXT,
                "xyz": (c["x"], c["y"], 0.3),
                "scale": (0.0, 0.0, 0.15),
                "rgba": (1.0, 1.0, 1.0, 1.0),
                "text": f"{c['reward']:.1f}",
            }
        )
    bag.write("/candidates", TYPES["candidates"], stamp, ros2.marker_array(stamp, markers))


def _write_panorama(bag: _Bag, p, voxel_m: float) -> None:
    stamp = _ns(p.t)
    ns = ros_name(p.robot)
    base, camera = f"{ns}/base_link", f"{ns}/panorama"
    frames = [
        ("map", base, (p.x, p.y, 0.0), ros2.yaw_quaternion(p.yaw)),
        (base, camera, (0.0, 0.0, p.camera_height_m), (0.0, 0.0, 0.0, 1.0)),
    ]
    bag.write("/tf", TYPES["tf"], stamp, ros2.tf_message(stamp, frames))
    if p.color_png is not None and p.depth_png is not None:
        for kind, png in (("color", p.color_png), ("depth", p.depth_png)):
            data = ros2.compressed_image(stamp, camera, "png", png())
            bag.write(topic_of(kind, p.robot), TYPES[kind], stamp, data)
    cloud = panorama_cloud(p, voxel_m)
    if cloud is not None:
        data = ros2.point_cloud(stamp, "map", *cloud)
        bag.write(topic_of("points", p.robot), TYPES["points"], stamp, data)
    scan = _scan(p)
    if scan is not None:
        angle_min, increment, ranges = scan
        data = ros2.laser_scan(stamp, base, angle_min, increment, ranges, p.z_max_m)
        bag.write(topic_of("scan", p.robot), TYPES["scan"], stamp, data)


def _scan(p) -> tuple[float, float, np.ndarray] | None:
    """(angle_min, increment, ranges) of the planning scan in the robot's frame (angles from
    its heading, counter-clockwise), beams sorted by angle; the stored scan, or the depth
    panorama's horizon when none is stored."""
    if p.angles_rad is not None and len(p.angles_rad):
        angles, ranges = p.angles_rad, p.ranges_m
    else:
        scan = horizon_scan(p)
        if scan is None:
            return None
        angles, ranges = scan
    relative = (np.asarray(angles) - p.yaw + math.pi) % (2 * math.pi) - math.pi
    order = np.argsort(relative, kind="stable")
    relative, ranges = relative[order], np.asarray(ranges, dtype=np.float64)[order]
    increment = 2 * math.pi / len(relative)
    return float(relative[0]), increment, ranges
