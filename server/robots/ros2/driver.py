"""Nav2Driver: the RobotDriver of a ROS 2 robot, driving with Nav2 and shooting its camera.

A goal becomes one NavigateToPose action (the server's path is Vantage's plan; Nav2 plans
its own way to the end of it); a capture turns in place with Nav2 Spin, a frame every
2 pi / frames, or reads one 360 degree camera image pair. Frames are stitched by Vantage's
own stitch and scanned by its planning_scan. A rejected or aborted goal raises GoalFailedError,
which the client reports as `goal_failed`; a cancelled drive (the server's hold or stop)
cancels the Nav2 goal. Missing topics, wrong frames and a lost router are waited out with a
message and backoff, never a traceback.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time

import numpy as np

from server.robots.camera import SCAN_BEAMS, Frame, planning_scan
from server.robots.client import CaptureResult, GoalFailedError, RobotDriver
from server.robots.ros2 import interfaces as ri
from server.robots.ros2.config import Ros2Config
from server.robots.ros2.keys import ActionKeys, key_of
from server.robots.ros2.link import LinkError, ZenohLink
from server.robots.ros2.sensors import (
    ImageError,
    PoseError,
    PoseTracker,
    color_array,
    depth_array,
    intrinsics,
)
from server.robots.sensing import as_reported

log = logging.getLogger("vantage.ros2")
BEAMS = SCAN_BEAMS
CANCEL_WAIT_S = 0.8
"""A cancel is sent at once and waited for this long: a console stop must reach Nav2 in 1 s."""


class Nav2Driver(RobotDriver):
    """Drives a Nav2 robot over a ZenohLink (keys of zenoh-bridge-ros2dds)."""

    def __init__(self, link: ZenohLink, config: Ros2Config, panorama_width: int):
        self.link = link
        self.config = config
        self.panorama_width = panorama_width
        ns = config.zenoh.namespace
        self.navigate = ActionKeys.of(config.actions.navigate_to_pose, ns)
        self.spin = ActionKeys.of(config.actions.spin, ns)
        pose = config.pose
        self.pose_topic = pose.amcl_topic if pose.source == "amcl_pose" else pose.tf_topic
        self.pose_key = key_of(self.pose_topic, ns)
        cam = config.camera
        self.color_key = key_of(cam.color_topic, ns)
        self.depth_key = key_of(cam.depth_topic, ns)
        self.info_key = key_of(cam.info_topic, ns)
        f = config.frames
        self.tracker = PoseTracker(pose.source, f.map, f.odom, f.base)

    def attach(self) -> None:
        """Subscribe to the pose and camera topics (after the link is open)."""
        ri.warm_up()
        self.link.subscribe(self.pose_key, self._on_pose)
        for key in (self.color_key, self.depth_key, self.info_key):
            self.link.subscribe(key)

    def _on_pose(self, payload: bytes) -> None:
        try:
            self.tracker.feed(payload)
        except ri.CdrError as exc:
            self.tracker.problem = f"{self.pose_topic}: {exc}"

    # -- waiting with messages ------------------------------------------------------------

    async def _retry(self, what: str, attempt, errors=(PoseError, ImageError, LinkError)):
        """attempt() until it returns; each failure is logged with the wait before the next."""
        retry = self.config.retry
        delay = retry.initial_s
        while True:
            try:
                result = attempt()
                return await result if asyncio.iscoroutine(result) else result
            except errors as exc:
                log.warning("%s: %s; retrying in %.1f s", what, exc, delay)
                await asyncio.sleep(delay)
                delay = min(retry.max_s, delay * 2)

    async def current_pose(self) -> tuple[float, float, float]:
        def attempt():
            return self.tracker.pose(self.config.retry.topic_timeout_s)

        try:
            return attempt()
        except PoseError:
            return await self._retry(f"waiting for the robot's pose on {self.pose_topic}", attempt)

    async def _call(self, key: str, payload: bytes, what: str, timeout_s: float) -> bytes:
        async def attempt():
            if not self.link.connected():
                raise LinkError(f"the Zenoh router at {self.link.endpoint} is not reachable")
            return await self.link.call(key, payload, timeout_s)

        return await self._retry(what, attempt)

    async def _result(self, action: str, keys: ActionKeys, goal_id: bytes, timeout_s: float):
        """The goal's final status; the result query is asked again after a lost link."""

        async def attempt():
            call = asyncio.ensure_future(
                self._call(keys.get_result, ri.result_request(action, goal_id), what, timeout_s)
            )
            try:
                while not call.done():
                    await asyncio.wait({call}, timeout=0.2)
                    if not call.done() and not self.link.connected():
                        raise LinkError("the link was lost while the goal ran")
                return ri.goal_status(call.result())
            finally:
                call.cancel()

        what = f"{action.rsplit('/', 1)[-1]} result"
        return await self._retry(what, attempt, (LinkError, ri.CdrError))

    async def _cancel(self, keys: ActionKeys, goal_id: bytes) -> None:
        try:
            await asyncio.wait_for(
                self.link.call(keys.cancel_goal, ri.cancel_request(goal_id), CANCEL_WAIT_S),
                CANCEL_WAIT_S,
            )
            log.info("cancelled the Nav2 goal")
        except (LinkError, TimeoutError) as exc:
            log.warning("could not confirm the Nav2 cancel (%s)", exc)

    # -- driving ----------------------------------------------------------------------------

    async def drive(self, path_xy, report_pose) -> None:
        try:
            await self._drive(path_xy, report_pose)
        except (ri.CdrError, ImageError) as exc:
            raise GoalFailedError(f"the robot's answer could not be read: {exc}") from None

    async def capture(self) -> CaptureResult:
        try:
            return await self._capture()
        except (ri.CdrError, ImageError) as exc:
            raise GoalFailedError(f"no panorama: {exc}") from None

    async def _drive(self, path_xy, report_pose) -> None:
        t_goal = time.monotonic()
        gx, gy = path_xy[-1]
        x, y, _ = await self.current_pose()
        # A one-point path is the first goal, "where you stand": the real robot's pose is
        # where it stands, whatever start the mission was given.
        if len(path_xy) == 1 or math.hypot(gx - x, gy - y) <= self.config.actions.goal_tolerance_m:
            return
        px, py = path_xy[-2] if len(path_xy) > 1 else (x, y)
        heading = math.atan2(gy - py, gx - px)
        goal_id = ri.new_goal_id()
        request = ri.navigate_request(goal_id, self.config.frames.map, gx, gy, heading, time.time())
        timeout = self.config.actions.reply_timeout_s
        t_sent = time.monotonic()
        reply = await self._call(self.navigate.send_goal, request, "NavigateToPose goal", timeout)
        # The adapter's own share of the time between the server's goal and Nav2's.
        log.info(
            "NavigateToPose to (%.2f, %.2f) sent %.1f ms after the server's goal",
            gx,
            gy,
            (t_sent - t_goal) * 1000,
        )
        if not ri.accepted(reply, ri.NAVIGATE_TO_POSE):
            raise GoalFailedError(f"Nav2 rejected the goal ({gx:.2f}, {gy:.2f})")
        reporter = asyncio.create_task(self._report(report_pose))
        try:
            status = await self._result(
                ri.NAVIGATE_TO_POSE, self.navigate, goal_id, self.config.actions.goal_timeout_s
            )
        except asyncio.CancelledError:
            await self._cancel(self.navigate, goal_id)
            raise
        finally:
            reporter.cancel()
        name = ri.STATUS_NAMES.get(status, f"status {status}")
        log.info(
            "Nav2 %s the goal (%.2f, %.2f) after %.2f s", name, gx, gy, time.monotonic() - t_sent
        )
        if status != ri.GoalStatus.SUCCEEDED:
            raise GoalFailedError(f"Nav2 {name} the goal ({gx:.2f}, {gy:.2f})")

    async def _report(self, report_pose) -> None:
        while True:
            await asyncio.sleep(self.config.pose.report_period_s)
            # drive() and capture() say what is missing when they need a pose.
            with contextlib.suppress(PoseError):
                await report_pose(*self.tracker.pose(self.config.retry.topic_timeout_s))

    async def _turn(self, angle_rad: float) -> None:
        allowance = self.config.actions.spin_allowance_s
        goal_id = ri.new_goal_id()
        request = ri.spin_request(goal_id, angle_rad, allowance)
        timeout = self.config.actions.reply_timeout_s
        reply = await self._call(self.spin.send_goal, request, "Spin goal", timeout)
        if not ri.accepted(reply, ri.SPIN):
            raise GoalFailedError("Nav2 rejected the Spin for the panorama")
        try:
            status = await self._result(ri.SPIN, self.spin, goal_id, allowance + timeout)
        except asyncio.CancelledError:
            await self._cancel(self.spin, goal_id)
            raise
        if status != ri.GoalStatus.SUCCEEDED:
            name = ri.STATUS_NAMES.get(status, f"status {status}")
            raise GoalFailedError(f"Nav2 {name} the Spin for the panorama")

    # -- capturing --------------------------------------------------------------------------

    async def _fresh(self, keys) -> list[bytes]:
        """Payloads of keys that all arrived after this call (the camera has settled)."""
        cam = self.config.camera
        seen = {k: self.link.latest(k).count for k in keys}
        topics = {self.color_key: cam.color_topic, self.depth_key: cam.depth_topic}
        topics[self.info_key] = cam.info_topic

        def attempt():
            got = {k: self.link.latest(k) for k in keys}
            stale = [topics.get(k, k) for k in keys if got[k].count <= seen[k]]
            if stale:
                raise ImageError(f"no new message on {', '.join(stale)}")
            return [got[k].payload for k in keys]

        deadline = time.monotonic() + cam.frame_timeout_s
        while time.monotonic() < deadline:
            try:
                return attempt()
            except ImageError:
                await asyncio.sleep(0.01)
        return await self._retry("waiting for camera frames", attempt)

    async def _frame(self) -> Frame:
        cam = self.config.camera
        color_b, depth_b, info_b = await self._fresh(
            (self.color_key, self.depth_key, self.info_key)
        )
        x, y, yaw = await self.current_pose()
        color = color_array(ri.decode(color_b, ri.IMAGE))
        depth = depth_array(ri.decode(depth_b, ri.IMAGE))
        if color.shape[:2] != depth.shape:
            raise GoalFailedError(
                f"depth {depth.shape[1]} x {depth.shape[0]} px differs from colour "
                f"{color.shape[1]} x {color.shape[0]} px: set camera.depth_topic to the "
                "depth registered to colour"
            )
        depth[(depth < cam.min_depth_m) | (depth > cam.max_depth_m)] = 0.0
        fx, fy, cx, cy = intrinsics(ri.decode(info_b, ri.CAMERA_INFO))
        return Frame(color, depth, x, y, yaw + cam.yaw_offset_rad, cam.height_m, fx, fy, cx, cy)

    async def _capture(self) -> CaptureResult:
        cam = self.config.camera
        if cam.mode == "panorama":
            return await self._capture_panorama()
        frames = []
        for k in range(cam.frames):
            frames.append(await self._frame())
            if k < cam.frames - 1:
                await self._turn(2 * math.pi / cam.frames)
        return await asyncio.to_thread(self._stitch, frames)

    def _stitch(self, frames: list[Frame]) -> CaptureResult:
        from server.robots.stitch import encode_color_png, encode_depth_png, stitch

        cam = self.config.camera
        p = stitch(frames, self.panorama_width, frames[0].yaw, cam.vertical_fov_deg)
        ranges = planning_scan(frames, BEAMS, cam.min_depth_m, cam.max_depth_m)
        return self._result_of(p, encode_color_png(p), encode_depth_png(p), ranges)

    def _result_of(self, p, color_png, depth_png, ranges) -> CaptureResult:
        angles, ranges = as_reported(2 * math.pi * np.arange(BEAMS) / BEAMS, ranges)
        cam = self.config.camera
        return CaptureResult(
            p.x,
            p.y,
            p.yaw,
            color_png,
            depth_png,
            angles,
            ranges,
            p.width,
            p.height,
            p.vertical_fov_deg,
            p.camera_height_m,
            cam.max_depth_m,
        )

    async def _capture_panorama(self) -> CaptureResult:
        color_b, depth_b = await self._fresh((self.color_key, self.depth_key))
        x, y, yaw = await self.current_pose()
        color = color_array(ri.decode(color_b, ri.IMAGE))
        depth = depth_array(ri.decode(depth_b, ri.IMAGE))
        return await asyncio.to_thread(self._resample, color, depth, x, y, yaw)

    def _resample(self, color, depth, x, y, yaw) -> CaptureResult:
        """A 360 camera's cylindrical pair (SPEC 3 geometry, depth as range) at our width."""
        from server.robots.stitch import (
            Panorama,
            encode_color_png,
            encode_depth_png,
            panorama_height,
        )

        cam = self.config.camera
        w = self.panorama_width
        h = panorama_height(w, cam.vertical_fov_deg)
        rows = (np.arange(h) * color.shape[0] // h)[:, None]
        cols = (np.arange(w) * color.shape[1] // w)[None, :]
        c, d = color[rows, cols], depth[rows, cols].astype(np.float32)
        d[(d < cam.min_depth_m) | (d > cam.max_depth_m)] = 0.0
        heading = yaw + cam.yaw_offset_rad
        p = Panorama(c, d, x, y, heading, w, h, cam.vertical_fov_deg, cam.height_m)
        # Beam j looks at 2 pi j / BEAMS: the column whose azimuth is nearest, central row.
        beams = 2 * math.pi * np.arange(BEAMS) / BEAMS
        u = np.floor(((heading + math.pi - beams) % (2 * math.pi)) / (2 * math.pi) * w)
        ranges = d[h // 2, u.astype(int) % w].astype(np.float64)
        ranges[ranges <= 0] = np.nan
        return self._result_of(p, encode_color_png(p), encode_depth_png(p), ranges)
