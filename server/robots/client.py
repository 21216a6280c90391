"""The robot client: connects a robot (simulated or real) to a Vantage server.

A real robot needs only this module and a RobotDriver that drives along a path and
captures a panorama (see examples/01_remote_robot.py). `kind: sim` robots are this same
client with SimulatedDriver, run by the server as asyncio tasks, or by `vantage robot --sim`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field

import numpy as np
import websockets
from websockets.exceptions import ConnectionClosed, InvalidStatus

from server.robots import protocol

log = logging.getLogger("vantage.robot")
PoseFn = Callable[[float, float, float], Awaitable[None]]


@dataclass(frozen=True)
class CaptureResult:
    """One stitched panorama and its planning scan (map frame, metres, radians)."""

    x: float
    y: float
    yaw: float
    color_png: bytes
    depth_png: bytes
    angles_rad: np.ndarray
    ranges_m: np.ndarray
    width: int
    height: int
    vertical_fov_deg: float = 45.0
    camera_height_m: float = 0.5
    z_max_m: float = 4.5

    def frame(self, index: int) -> bytes:
        """The panorama upload of this capture as the robot's panorama `index`."""
        return protocol.panorama_frame(
            index,
            self.x,
            self.y,
            self.yaw,
            self.color_png,
            self.depth_png,
            self.angles_rad,
            self.ranges_m,
            width=self.width,
            height=self.height,
            vertical_fov_deg=self.vertical_fov_deg,
            camera_height_m=self.camera_height_m,
            z_max_m=self.z_max_m,
        )


class RobotDriver(ABC):
    """What a robot must do for the client: go somewhere, then capture a panorama."""

    async def start(self, pose: tuple[float, float, float]) -> None:  # noqa: B027
        """The server's idea of the robot's pose (a real robot may ignore it)."""

    @abstractmethod
    async def drive(self, path_xy: list[tuple[float, float]], report_pose: PoseFn) -> None:
        """Follow the path (metres, map frame); cancelled when the server says hold."""

    @abstractmethod
    async def capture(self) -> CaptureResult: ...


class SimulatedDriver(RobotDriver):
    """A robot in a simulated world: drives in (path length / speed) * time_scale seconds."""

    def __init__(self, world, panorama_width: int, speed_mps=0.5, time_scale=0.0, seed=0):
        from server.robots.camera import Camera
        from server.robots.sensing import SimulatedSensor

        self.camera = Camera()
        self.sensor = SimulatedSensor(world, self.camera, panorama_width, seed=seed)
        self.speed_mps = speed_mps
        self.time_scale = time_scale
        self.pose = (0.0, 0.0, 0.0)

    async def start(self, pose) -> None:
        self.pose = tuple(pose)

    async def drive(self, path_xy, report_pose) -> None:
        x, y, yaw = self.pose
        stride = max(1, len(path_xy) // 5)  # a handful of pose updates per goal
        for k, (px, py) in enumerate(path_xy):
            step = math.hypot(px - x, py - y)
            if step > 1e-9:
                yaw = math.atan2(py - y, px - x)
            if self.time_scale > 0:
                await asyncio.sleep(step / self.speed_mps * self.time_scale)
            x, y = px, py
            self.pose = (x, y, yaw)
            if k % stride == 0 or k == len(path_xy) - 1:
                await report_pose(x, y, yaw)

    async def capture(self) -> CaptureResult:
        return await asyncio.to_thread(self._capture)

    def _capture(self) -> CaptureResult:
        from server.robots.stitch import encode_color_png, encode_depth_png

        x, y, yaw = self.pose
        obs = self.sensor.observe(x, y, yaw)
        p = obs.panorama
        return CaptureResult(
            x,
            y,
            yaw,
            encode_color_png(p),
            encode_depth_png(p),
            obs.angles_rad,
            obs.ranges_m,
            p.width,
            p.height,
            p.vertical_fov_deg,
            p.camera_height_m,
            self.camera.max_depth_m,
        )


class GoalFailedError(Exception):
    """Raised by RobotDriver.drive when the robot cannot reach the goal; the client sends
    `goal_failed` with this message and the server plans again."""


class ClientError(Exception):
    """The server refused the robot (bad token, unsupported protocol), or the robot gave up
    on an unreachable server."""


DEFAULT_GIVE_UP_AFTER_S = 300.0
"""How long a robot keeps retrying a server it cannot reach (`vantage robot --give-up-after`):
long enough for a server restart, short enough that a robot whose server is gone stops."""


@dataclass
class RobotClient:
    """One robot's connection loop: hello, goals, captures, uploads; reconnects on 1012."""

    url: str
    token: str
    driver: RobotDriver
    api_key: str | None = None
    max_message_bytes: int = 64 * 1024 * 1024
    reconnect_delay_s: float = 0.2
    give_up_after_s: float | None = DEFAULT_GIVE_UP_AFTER_S
    """Raise ClientError after this long without a connection (None or 0: retry forever)."""
    name: str = "robot"
    next_index: int = 0
    acked: list[int] = field(default_factory=list)
    patches_received: int = 0
    patch_bytes: int = 0
    teammate_goals: dict[str, tuple[float, float] | None] = field(default_factory=dict)
    control_bytes_sent: int = 0
    """Bytes sent, images excluded (messages, panorama headers and scans)."""
    control_bytes_received: int = 0
    """Bytes received: every server message, teammates' patches included."""
    _connected_at: float = field(default=0.0, init=False, repr=False)
    """time.monotonic() of the last welcome."""

    async def run(self) -> str:
        """Serve until the server stops this robot; returns the stop reason. Raises
        ClientError when refused, or after give_up_after_s without a connection."""
        delay = self.reconnect_delay_s
        self._connected_at = last_contact = time.monotonic()
        while True:
            try:
                return await self._session()
            except ConnectionClosed as exc:
                code = exc.rcvd.code if exc.rcvd else 1006
                if code == protocol.CLOSE_NORMAL:
                    return exc.rcvd.reason or "closed"
                if code == protocol.CLOSE_REPLACED:  # another connection is this robot now
                    return exc.rcvd.reason or "replaced by a newer connection"
                if code in (protocol.CLOSE_BAD_TOKEN, protocol.CLOSE_BAD_VERSION):
                    raise ClientError(f"server refused the robot: {exc.rcvd.reason}") from None
                if code == protocol.CLOSE_UNAUTHORIZED:  # retrying cannot bring the key
                    raise ClientError(
                        f"server refused the robot: {exc.rcvd.reason}; give the server's key "
                        "with --api-key or VANTAGE_ROBOT_API_KEY"
                    ) from None
                log.info("%s: connection closed (%s), reconnecting", self.name, code)
            except (TimeoutError, OSError, InvalidStatus) as exc:
                log.info("%s: cannot reach the server (%s), retrying", self.name, exc)
            if self._connected_at > last_contact:  # this session was welcomed: start afresh
                last_contact, delay = time.monotonic(), self.reconnect_delay_s
            waited, limit = time.monotonic() - last_contact, self.give_up_after_s
            if limit and waited >= limit:
                raise ClientError(
                    f"gave up: no connection to {self.url} for {waited:.0f} s (--give-up-after)"
                )
            await asyncio.sleep(min(delay, limit - waited) if limit else delay)
            delay = min(5.0, delay * 2)

    async def _session(self) -> str:
        headers = {"Authorization": f"Bearer {self.api_key}"} if self.api_key else None
        async with websockets.connect(
            self.url,
            max_size=self.max_message_bytes,
            additional_headers=headers,
            open_timeout=10,
        ) as ws:
            await self._send(
                ws,
                protocol.Hello(
                    protocol=protocol.PROTOCOL_VERSION, token=self.token, software="vantage-client"
                ),
            )
            first = protocol.parse_server_text(await asyncio.wait_for(ws.recv(), 30))
            if isinstance(first, protocol.Stop):
                return first.reason
            if not isinstance(first, protocol.Welcome):
                raise ClientError(f"expected welcome, got {first.type}")
            self.next_index = first.next_index
            self._connected_at = time.monotonic()
            await self.driver.start(first.pose)
            beat = asyncio.create_task(self._heartbeat(ws, first.heartbeat_seconds))
            work: asyncio.Task | None = None
            try:
                async for raw in ws:
                    self.control_bytes_received += len(raw)
                    if isinstance(raw, bytes):
                        _header, payloads = protocol.decode_binary(raw)
                        self.patches_received += 1
                        self.patch_bytes += len(payloads.get("patch", b""))
                        continue
                    message = protocol.parse_server_text(raw)
                    if isinstance(message, protocol.Goal | protocol.Hold) and work:
                        work.cancel()
                        work = None
                    if isinstance(message, protocol.Goal):
                        work = asyncio.create_task(self._goal(ws, message))
                    elif isinstance(message, protocol.Ack):
                        self.acked.append(message.index)
                        self.next_index = max(self.next_index, message.index + 1)
                    elif isinstance(message, protocol.TeammateGoal):
                        self.teammate_goals[message.robot] = message.goal
                    elif isinstance(message, protocol.Stop):
                        return message.reason
                    elif isinstance(message, protocol.Error):
                        log.warning("%s: server error: %s", self.name, message.message)
            finally:
                beat.cancel()
                if work:
                    work.cancel()
                    with contextlib.suppress(BaseException):
                        await work
        raise ConnectionClosed(ws.close_rcvd, ws.close_sent)

    async def _send(self, ws, message) -> None:
        text = protocol.encode_text(message)
        self.control_bytes_sent += len(text)
        await ws.send(text)

    async def _heartbeat(self, ws, period_s: float) -> None:
        seq = 0
        with contextlib.suppress(ConnectionClosed):
            while True:
                await asyncio.sleep(period_s)
                seq += 1
                await self._send(ws, protocol.Heartbeat(seq=seq))

    async def _goal(self, ws, goal: protocol.Goal) -> None:
        async def report(x, y, yaw):
            await self._send(ws, protocol.Pose(x=x, y=y, yaw=yaw))

        try:
            try:
                await self.driver.drive([tuple(p) for p in goal.path], report)
                c = await self.driver.capture()
            except GoalFailedError as exc:
                log.warning("%s: goal %d failed: %s", self.name, goal.goal_id, exc)
                await self._send(
                    ws, protocol.GoalFailed(goal_id=goal.goal_id, reason=str(exc)[:500])
                )
                return
            frame = c.frame(self.next_index)
            self.control_bytes_sent += len(frame) - len(c.color_png) - len(c.depth_png)
            await ws.send(frame)
        except ConnectionClosed:
            pass


SIM_GIVE_UP_AFTER_S = 60.0
"""A server's own simulated robots give up sooner: a restarted server starts new ones."""


async def run_simulated_robot(
    url, token, world, panorama_width, settings, name="sim", seed=0
) -> str:
    """A `kind: sim` robot, run by the server in its own event loop."""
    driver = SimulatedDriver(
        world, panorama_width, settings.sim_speed_mps, settings.sim_time_scale, seed
    )
    client = RobotClient(
        url,
        token,
        driver,
        api_key=settings.api_key,
        max_message_bytes=settings.max_ws_message_bytes,
        give_up_after_s=SIM_GIVE_UP_AFTER_S,
        name=name,
    )
    try:
        return await client.run()
    except ClientError as exc:
        log.warning("%s: %s", name, exc)
        return str(exc)


async def run_simulated_robot_process(
    url, token, world_name, panorama_width, settings, name="sim", seed=0
) -> str:
    """A `kind: sim` robot as a `vantage robot --sim` child process (its own GIL and core)."""
    import os
    import sys

    cmd = [
        sys.executable,
        "-m",
        "server.cli",
        "robot",
        "--sim",
        "--server",
        url,
        "--world",
        world_name,
        "--panorama-width",
        str(panorama_width),
        "--time-scale",
        str(settings.sim_time_scale),
        "--seed",
        str(seed),
        "--give-up-after",
        str(SIM_GIVE_UP_AFTER_S),
    ]
    # The token and key go through the environment, not the command line (ps shows argv).
    env = {**os.environ, "VANTAGE_ROBOT_TOKEN": token}
    if settings.api_key:
        env["VANTAGE_ROBOT_API_KEY"] = settings.api_key
    # Niced: rendering a robot's frames must not take the CPU from the API and the planners.
    process = await asyncio.create_subprocess_exec(
        *cmd,
        env=env,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.DEVNULL,
        preexec_fn=_child_of_the_server,
    )
    try:
        out, _ = await process.communicate()
        return out.decode(errors="replace").strip() or f"exit {process.returncode}"
    finally:
        if process.returncode is None:
            process.terminate()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(process.wait(), 5)
            if process.returncode is None:
                process.kill()


def _child_of_the_server() -> None:
    """In a simulated robot's process before it runs: niced, and (on Linux) sent SIGTERM
    when the server that started it dies, even by kill -9, so no robot outlives its server."""
    import ctypes
    import os
    import signal

    os.nice(10)
    try:
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the robot's own reconnect limit applies
        pass
