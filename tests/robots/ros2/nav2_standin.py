"""A stand-in for Nav2 (with AMCL and an RGB-D camera) on a real Zenoh session, for tests.

This is not Nav2 and not ROS: it is the part of a Nav2 robot that zenoh-bridge-ros2dds puts
on Zenoh, played by a simulated robot in a Vantage world, so the adapter is tested on real
Zenoh sessions with real CDR (rosbags) and nothing mocked inside it. Like the bridge, it
publishes topics on plain keys (`amcl_pose`, `tf`, the camera's Image and CameraInfo) and
serves NavigateToPose and Spin as `<action>/_action/{send_goal,get_result,cancel_goal}`
queryables, replying to get_result when the goal ends, as Nav2's action server does. It
drives in straight lines at `speed_mps` (Vantage's paths are collision-free; Nav2 would plan
its own), turns at `spin_rad_s`, and renders camera frames from the world.

Knobs for the tests: `abort_goals` (which NavigateToPose goals, counted from 1, abort at
once), `pose_frame` (a wrong frame), `publish_pose` (a missing topic), cut() and restore()
(the link lost and back: the session is closed and opened again on the same port, while the
robot keeps moving). `events` records (monotonic s, what, detail) for measurements.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh

from server.robots.camera import Camera, render_frames
from server.robots.ros2 import interfaces as ri
from server.robots.ros2.keys import ActionKeys, key_of
from server.robots.ros2.sensors import image_msg
from server.robots.stitch import render_panorama

S = ri.GoalStatus
TICK_S = 0.01


@dataclass
class StandInGoal:
    action: str
    goal_id: bytes
    target: tuple[float, float, float]
    """NavigateToPose: (x, y, yaw); Spin: (angle to turn, 0, 0)."""
    status: int = S.EXECUTING
    abort_after_m: float | None = None
    progress: float = 0.0
    waiting: list = field(default_factory=list)
    """get_result queries not answered yet (kept alive: a dropped query is finished)."""


class Nav2StandIn:
    """A simulated Nav2 robot serving one Zenoh endpoint (peer mode, listening on port)."""

    def __init__(
        self,
        world,
        port: int,
        start: tuple[float, float, float],
        *,
        camera: Camera | None = None,
        pose_source: str = "amcl_pose",
        speed_mps: float = 1.5,
        spin_rad_s: float = 8.0,
        camera_hz: float = 20.0,
        map_from_odom: tuple[float, float, float] = (0.4, -0.3, 0.25),
        panorama_width: int | None = None,
    ):
        self.world = world
        self.port = port
        self.x, self.y, self.yaw = start
        self.camera = camera or Camera(width_px=120, height_px=90)
        self.pose_source = pose_source
        self.speed_mps = speed_mps
        self.spin_rad_s = spin_rad_s
        self.camera_hz = camera_hz
        self.map_from_odom = map_from_odom
        self.panorama_width = panorama_width
        self.color_encoding = "rgb8"
        """Another name (yuv422) sends frames the adapter cannot read."""
        """Set: the camera is a 360 one, publishing SPEC 3 cylindrical pairs this wide."""
        self.pose_frame = "map"
        self.publish_pose = True
        self.abort_goals: set[int] = set()
        self.nav_goals = 0
        self.events: list[tuple[float, str, str]] = []
        self.session = None
        self._lock = threading.RLock()
        self._goals: dict[bytes, StandInGoal] = {}
        self._active: StandInGoal | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # -- life -------------------------------------------------------------------------------

    def start(self) -> Nav2StandIn:
        self._open()
        for loop in (self._motion, self._pose_loop, self._camera_loop):
            t = threading.Thread(target=loop, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def _open(self) -> None:
        config = {
            "mode": "peer",
            "listen": {"endpoints": [f"tcp/127.0.0.1:{self.port}"]},
            "scouting": {"multicast": {"enabled": False}},
        }
        session = zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
        self._queryables = []
        for action in (ri.NAVIGATE_TO_POSE, ri.SPIN):
            keys = ActionKeys.of("/navigate_to_pose" if action == ri.NAVIGATE_TO_POSE else "/spin")
            for key, serve in (
                (keys.send_goal, self._on_send_goal),
                (keys.get_result, self._on_get_result),
                (keys.cancel_goal, self._on_cancel),
            ):
                self._queryables.append(session.declare_queryable(key, _bound(serve, action)))
        with self._lock:
            self.session = session

    def cut(self) -> None:
        """The link is lost: the session closes; the robot carries on with its goal."""
        with self._lock:
            session, self.session = self.session, None
            for goal in self._goals.values():
                goal.waiting.clear()
        self.events.append((time.monotonic(), "cut", ""))
        session.close()

    def restore(self) -> None:
        self._open()
        self.events.append((time.monotonic(), "restore", ""))

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(5)
        if self.session is not None:
            self.cut()

    def _put(self, key: str, payload: bytes) -> None:
        with self._lock:
            session = self.session
        if session is not None:
            with contextlib.suppress(zenoh.ZError):  # closed by cut() meanwhile
                session.put(key, payload)

    # -- actions ------------------------------------------------------------------------------

    def _on_send_goal(self, action: str, query) -> None:
        request = ri.decode(query.payload.to_bytes(), f"{action}_SendGoal_Request")
        goal_id = bytes(request.goal_id.uuid)
        if action == ri.NAVIGATE_TO_POSE:
            p = request.goal.pose.pose
            target = (p.position.x, p.position.y, ri.yaw_of(p.orientation))
            self.nav_goals += 1
            # Aborted where it stands, as Nav2 does when its planner finds no path (half way
            # along a straight line could be inside a table: the stand-in ignores obstacles).
            abort = 0.0 if self.nav_goals in self.abort_goals else None
            goal = StandInGoal(action, goal_id, target, abort_after_m=abort)
            self.events.append((time.monotonic(), "navigate", f"{target[0]:.2f},{target[1]:.2f}"))
        else:
            goal = StandInGoal(action, goal_id, (float(request.goal.target_yaw), 0.0, 0.0))
            self.events.append((time.monotonic(), "spin", f"{goal.target[0]:.3f}"))
        with self._lock:
            if self._active is not None and self._active.status == S.EXECUTING:
                self._finish(self._active, S.ABORTED)  # Nav2 preempts the running goal
            self._goals[goal_id] = goal
            self._active = goal
        response = ri.make(
            f"{action}_SendGoal_Response", accepted=True, stamp=ri.stamp(time.time())
        )
        query.reply(query.key_expr, ri.encode(response, f"{action}_SendGoal_Response"))

    def _on_get_result(self, action: str, query) -> None:
        request = ri.decode(query.payload.to_bytes(), f"{action}_GetResult_Request")
        with self._lock:
            goal = self._goals.get(bytes(request.goal_id.uuid))
            if goal is not None and goal.status == S.EXECUTING:
                goal.waiting.append(query)
                return
        self._reply_result(query, action, goal.status if goal else S.UNKNOWN)

    def _reply_result(self, query, action: str, status: int) -> None:
        if action == ri.NAVIGATE_TO_POSE:
            result = ri.make(f"{action}_Result", error_code=0, error_msg="")
        else:
            result = ri.make(f"{action}_Result", total_elapsed_time=ri.duration(0.0), error_code=0)
        response = ri.make(f"{action}_GetResult_Response", status=status, result=result)
        with contextlib.suppress(zenoh.ZError):  # its session was cut
            query.reply(query.key_expr, ri.encode(response, f"{action}_GetResult_Response"))
        if action == ri.NAVIGATE_TO_POSE:
            self.events.append((time.monotonic(), "navigate_result", status_name(status)))

    def _on_cancel(self, action: str, query) -> None:
        request = ri.decode(query.payload.to_bytes(), ri.CANCEL_REQUEST)
        goal_id = bytes(request.goal_info.goal_id.uuid)
        canceling = []
        with self._lock:
            for goal in self._goals.values():
                if goal.status == S.EXECUTING and goal_id in (goal.goal_id, bytes(16)):
                    canceling.append(
                        ri.make(
                            "action_msgs/msg/GoalInfo",
                            goal_id=request.goal_info.goal_id,
                            stamp=ri.stamp(time.time()),
                        )
                    )
                    self._finish(goal, S.CANCELED)
        self.events.append((time.monotonic(), "cancel", action))
        response = ri.make(ri.CANCEL_RESPONSE, return_code=0, goals_canceling=canceling)
        query.reply(query.key_expr, ri.encode(response, ri.CANCEL_RESPONSE))

    def _finish(self, goal: StandInGoal, status: int) -> None:
        """With the lock held."""
        goal.status = status
        waiting, goal.waiting = goal.waiting, []
        for query in waiting:
            self._reply_result(query, goal.action, status)
        if goal is self._active:
            self._active = None

    def _motion(self) -> None:
        while not self._stop.wait(TICK_S):
            with self._lock:
                goal = self._active
                if goal is None:
                    continue
                if goal.action == ri.SPIN:
                    step = min(self.spin_rad_s * TICK_S, abs(goal.target[0]) - goal.progress)
                    self.yaw = math.remainder(
                        self.yaw + math.copysign(step, goal.target[0]), math.tau
                    )
                    goal.progress += step
                    if goal.progress >= abs(goal.target[0]) - 1e-9:
                        self._finish(goal, S.SUCCEEDED)
                    continue
                gx, gy, gyaw = goal.target
                left = math.hypot(gx - self.x, gy - self.y)
                step = min(self.speed_mps * TICK_S, left)
                if left > 1e-9:
                    self.yaw = math.atan2(gy - self.y, gx - self.x)
                    self.x += step * (gx - self.x) / left
                    self.y += step * (gy - self.y) / left
                goal.progress += step
                if goal.abort_after_m is not None and goal.progress >= goal.abort_after_m:
                    self._finish(goal, S.ABORTED)
                elif left - step <= 1e-9:
                    self.yaw = gyaw
                    self._finish(goal, S.SUCCEEDED)

    # -- topics -------------------------------------------------------------------------------

    def pose(self) -> tuple[float, float, float]:
        with self._lock:
            return self.x, self.y, self.yaw

    def _pose_loop(self) -> None:
        k = 0
        while not self._stop.wait(0.05):
            k += 1
            if not self.publish_pose:
                continue
            x, y, yaw = self.pose()
            now = time.time()
            if self.pose_source == "amcl_pose":
                msg = ri.make(
                    ri.POSE_WITH_COVARIANCE,
                    header=ri.header(self.pose_frame, now),
                    pose=ri.make(
                        "geometry_msgs/msg/PoseWithCovariance",
                        pose=ri.pose_msg(x, y, yaw),
                        covariance=np.zeros(36),
                    ),
                )
                self._put(key_of("/amcl_pose"), ri.encode(msg, ri.POSE_WITH_COVARIANCE))
                continue
            # tf: odom -> base_link often, map -> odom (AMCL's correction) in its own messages.
            ox, oy, oyaw = self.map_from_odom
            c, s = math.cos(-oyaw), math.sin(-oyaw)
            odom_base = (c * (x - ox) - s * (y - oy), s * (x - ox) + c * (y - oy), yaw - oyaw)
            edges = [(self.pose_frame, "odom", self.map_from_odom)] if k % 10 == 0 else []
            edges.append(("odom", "base_link", odom_base))
            self._put(key_of("/tf"), ri.encode(self._tf(edges, now), ri.TF_MESSAGE))

    @staticmethod
    def _tf(edges, now):
        transforms = []
        for parent, child, (x, y, yaw) in edges:
            q = ri.pose_msg(x, y, yaw).orientation
            t = ri.make(
                "geometry_msgs/msg/Transform",
                translation=ri.make("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=0.0),
                rotation=q,
            )
            transforms.append(
                ri.make(
                    "geometry_msgs/msg/TransformStamped",
                    header=ri.header(parent, now),
                    child_frame_id=child,
                    transform=t,
                )
            )
        return ri.make(ri.TF_MESSAGE, transforms=transforms)

    def _camera_loop(self) -> None:
        cam = self.camera
        k = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0]
        info = ri.make(
            ri.CAMERA_INFO,
            header=ri.header("camera", 0.0),
            height=cam.height_px,
            width=cam.width_px,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=np.array(k),
            r=np.eye(3).ravel(),
            p=np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], dtype=float),
            binning_x=0,
            binning_y=0,
            roi=ri.make(
                "sensor_msgs/msg/RegionOfInterest",
                x_offset=0,
                y_offset=0,
                height=0,
                width=0,
                do_rectify=False,
            ),
        )
        info_cdr = ri.encode(info, ri.CAMERA_INFO)
        while not self._stop.wait(1.0 / self.camera_hz):
            x, y, yaw = self.pose()
            if self.panorama_width is not None:
                self._publish_panorama(x, y, yaw)
                continue
            frame = render_frames(self.world, x, y, [yaw], cam)[0]
            now = time.time()
            depth_mm = np.round(frame.depth_m * 1000).astype(np.uint16)
            color = image_msg(frame.color, self.color_encoding, "camera", now)
            depth = image_msg(depth_mm, "16UC1", "camera", now)
            self._put(key_of("/camera/color/image_raw"), ri.encode(color, ri.IMAGE))
            self._put(
                key_of("/camera/aligned_depth_to_color/image_raw"), ri.encode(depth, ri.IMAGE)
            )
            self._put(key_of("/camera/color/camera_info"), info_cdr)

    def _publish_panorama(self, x: float, y: float, yaw: float) -> None:
        p = render_panorama(self.world, x, y, yaw, self.panorama_width, self.camera)
        now = time.time()
        color = image_msg(p.color, "rgb8", "camera360", now)
        depth = image_msg(p.depth_m.astype(np.float32), "32FC1", "camera360", now)
        self._put(key_of("/camera/color/image_raw"), ri.encode(color, ri.IMAGE))
        self._put(key_of("/camera/aligned_depth_to_color/image_raw"), ri.encode(depth, ri.IMAGE))


def status_name(status: int) -> str:
    return ri.STATUS_NAMES.get(status, str(status))


def _bound(serve, action: str):
    def handler(query) -> None:
        serve(action, query)

    return handler
