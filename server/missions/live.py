"""Live missions on the server: the mission core driven by robots over the protocol.

One LiveMission per active mission. The core (missions/core.py) decides; this module turns
its assignments into protocol messages, robots' uploads into captures, and stores both
(missions/records.py). Core calls, grid updates, planning and database writes run in the
mission's own worker thread (a one-thread executor, so they are serialised without locks
and the event loop stays free); the coroutines here only route messages.
"""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from sqlalchemy.exc import DBAPIError

from server.explore.patches import serialize_patch
from server.missions.core import Assignment, MissionCore, Phase, TeamRobot
from server.missions.records import MissionRecords
from server.missions.sim_robots import SimRobots
from server.missions.states import FINAL, MissionStatus, check_action
from server.robots import checks, protocol
from server.robots.fleet import RobotLink

log = logging.getLogger("vantage.missions")
S = MissionStatus
FAIL_TRIES = 30
FAIL_RETRY_S = 2.0
"""How long a failed mission waits for the database to take its failed status."""


@dataclass
class RobotRuntime:
    """One robot's connection and the core's view of it."""

    id: int
    """Its database row id."""
    kind: str
    team: TeamRobot
    link: RobotLink | None = None
    goal_id: int = 0
    planning: bool = False

    @property
    def index(self) -> int:
        return self.team.index

    @property
    def name(self) -> str:
        return self.team.name

    def public(self) -> dict:
        t = self.team
        return {
            "id": self.id,
            "name": t.name,
            "index": t.index,
            "kind": self.kind,
            "state": t.phase.value,
            "pose": {"x": t.x, "y": t.y, "yaw": t.yaw},
            "goal": None if t.goal is None else list(t.goal),
            "panoramas": t.captures,
            "travelled_m": round(t.travelled_m, 3),
        }


class LiveMission:
    """A mission with its core in memory, its robots' links and its simulated robots."""

    def __init__(self, service, mission_id: int):
        self.service = service
        self.id = mission_id
        self.executor = ThreadPoolExecutor(1, thread_name_prefix=f"mission-{mission_id}")
        self.records = MissionRecords(service.sessions, service.blobs, mission_id)
        self.robots: dict[int, RobotRuntime] = {}
        self.status = S.CREATED
        self._tasks: set[asyncio.Task] = set()
        self._failing = False
        """Whether a failed task has already sent the mission to FAILED (_report_failure)."""
        self._finishing = asyncio.Lock()
        """Held while the mission ends: a robot's last upload and a teammate's hold may both
        end it at once, and only the first may."""

    async def _work(self, fn, *args):
        """Run fn in the mission's worker thread."""
        return await asyncio.get_running_loop().run_in_executor(self.executor, fn, *args)

    def _load(self) -> None:
        """Read the mission and rebuild the core from every stored scan, in capture order."""
        stored = self.records.load()
        self.status = S(stored.status)
        self.world = self.service.catalog.get(stored.world)
        self.panorama_width = stored.panorama_width
        poses = [(r.name, r.x, r.y, r.yaw) for r in stored.robots]
        self.core = MissionCore.for_team(
            self.world.geometry,
            stored.planner,
            poses,
            stored.options,
            stored.max_panoramas,
            Phase.OFFLINE,
        )
        index_of = {r.id: r.index for r in stored.robots}
        for p in stored.panoramas:
            self.core.restore(index_of[p.robot_id], p.pose, p.angles, p.ranges, p.z_max_m)
        for r, team in zip(stored.robots, self.core.robots, strict=True):
            team.x, team.y, team.yaw, team.travelled_m = r.x, r.y, r.yaw, r.travelled_m
            if r.state == "stopped":
                team.phase = Phase.STOPPED
            self.robots[r.id] = RobotRuntime(r.id, r.kind, team)
        self.area_m2 = self.core.free_area_m2()
        self.sims = SimRobots(self, stored.seed)

    # -- lifecycle ------------------------------------------------------------------------

    async def open(self) -> None:
        self._loop = asyncio.get_running_loop()
        await self._work(self._load)

    def publish(self, event: dict) -> None:
        self.service.bus.publish(self.id, event)

    def _publish_from_worker(self, event: dict) -> None:
        """Worker thread: publish an event as soon as its row is committed, not once the
        work that follows it (the core's update, more writes) is done too. The event loop
        runs callbacks in the order they come, so one mission's events keep their order."""
        self._loop.call_soon_threadsafe(self.publish, event)

    async def _set_status(self, target: MissionStatus, termination: str | None = None) -> None:
        event = await self._work(self.records.write_status, target, termination)
        self.status = target
        self.publish(event)

    def _spawn(self, coro) -> None:
        task = asyncio.create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        task.add_done_callback(self._report_failure)

    def _report_failure(self, task: asyncio.Task) -> None:
        if task.cancelled() or task.exception() is None:
            return
        exc = task.exception()
        log.error("mission %s failed: %r", self.id, exc, exc_info=exc)
        if self.status not in FINAL and not self._failing:
            # Once: a finish that fails too must not spawn another, which would fail again
            # without end (400 log lines a second when its status could not be written).
            self._failing = True
            self._spawn(self._fail(f"internal error: {exc}"))

    async def _fail(self, reason: str) -> None:
        """End the mission as failed; while the database cannot take the status, try
        again every FAIL_RETRY_S for FAIL_TRIES tries (a restart recovers it after that)."""
        for _ in range(FAIL_TRIES - 1):
            try:
                await self.finish(S.FAILED, reason)
                return
            except DBAPIError as exc:
                log.warning("mission %s: cannot store its failure yet: %s", self.id, exc)
                await asyncio.sleep(FAIL_RETRY_S)
        await self.finish(S.FAILED, reason)

    async def act(self, action: str) -> None:
        """An operator's start, pause, resume or stop (IllegalTransitionError -> 409)."""
        target = check_action(self.status.value, action)
        if action in ("start", "resume"):
            await self._set_status(target)
            await self.sims.spawn()
            for r in self.robots.values():
                if r.link is not None and r.team.phase in (Phase.IDLE, Phase.DONE):
                    self._spawn(self._assign(r))
        elif action == "pause":
            await self._set_status(target)
            for r in self.robots.values():
                if r.link is not None:
                    await self._release(r, Phase.IDLE)
                    await r.link.send(protocol.Hold(reason="mission paused"))
        else:
            await self.finish(S.STOPPED, "operator stop")

    async def finish(self, final: MissionStatus, reason: str) -> None:
        async with self._finishing:
            if self.status not in FINAL:
                await self._end(final, reason)

    async def _end(self, final: MissionStatus, reason: str) -> None:
        if final is S.STOPPED and self.status is not S.STOPPING:
            if self.status is S.CREATED:
                await self._set_status(S.STOPPED, reason)
                final = None
            else:
                await self._set_status(S.STOPPING, reason)
        if final is not None:
            await self._set_status(final, reason)
        await self._work(self.core.stop)
        for r in self.robots.values():
            if r.link is not None:
                await r.link.send(protocol.Stop(reason=reason))
                await r.link.close(protocol.CLOSE_NORMAL, reason)
        await self.sims.cancel()
        self.executor.submit(self._prebuild_archive)
        self.service.forget(self)

    def _prebuild_archive(self) -> None:
        """Build the archive's map and point cloud now, so downloads only stream."""
        from server.missions.export import prebuild

        try:
            prebuild(self.service, self.id)
        except Exception:
            log.exception("mission %s: could not prebuild its archive", self.id)

    async def shutdown(self) -> None:
        """Server shutdown: robots are told to reconnect; everything acknowledged is stored."""
        for r in self.robots.values():
            if r.link is not None:
                await r.link.close(protocol.CLOSE_RECONNECT, "server restarting")
        await self.sims.cancel()
        self.executor.shutdown(wait=True)

    # -- robots ---------------------------------------------------------------------------

    async def write_robot(self, r: RobotRuntime, kind: str, data: dict, token_sha256=None):
        t = r.team
        event = await self._work(
            self.records.write_robot,
            r.id,
            t.phase.value,
            (t.x, t.y, t.yaw),
            kind,
            data,
            token_sha256,
        )
        self.publish(event)

    async def attach(self, robot_id: int, link: RobotLink) -> RobotRuntime | None:
        """Make link robot_id's connection; None (and the link closed) if the mission is over."""
        if self.status in FINAL:
            await link.send(protocol.Stop(reason=f"mission is {self.status.value}"))
            await link.close(protocol.CLOSE_NORMAL, f"mission is {self.status.value}")
            return None
        r = self.robots[robot_id]
        if r.link is not None and r.link is not link:
            # Unlinked first, so the old connection's detach (it ends as it closes) does not
            # mark the robot lost under its new one; its goal is released as a drop's is.
            old, r.link = r.link, None
            await old.close(protocol.CLOSE_REPLACED, "replaced by a newer connection")
            await self._release(r, Phase.IDLE)
        await self._work(self.core.connect, r.index)
        link.activate()
        settings = self.service.settings
        t = r.team
        await link.send(
            protocol.Welcome(
                mission=self.id,
                robot=t.name,
                robot_index=t.index,
                world=self.world.name,
                pose=(t.x, t.y, t.yaw),
                next_index=t.captures,
                panorama_width=self.panorama_width,
                heartbeat_seconds=settings.heartbeat_seconds,
                max_message_bytes=settings.max_ws_message_bytes,
            )
        )
        r.link = link  # only now: teammates' messages must not reach it before its welcome
        for other in self.robots.values():
            if other is not r and other.team.goal is not None:
                await link.send(protocol.TeammateGoal(robot=other.name, goal=other.team.goal))
        await self.write_robot(r, "robot_connected", {})
        if self.status is S.RUNNING:
            self._spawn(self._assign(r))
        return r

    async def detach(self, r: RobotRuntime, link: RobotLink) -> None:
        if r.link is not link:
            return
        r.link = None
        if self.status in FINAL:
            return
        try:
            await self._release(r, Phase.LOST)
            await self.write_robot(r, "robot_lost", {})
        finally:  # even when the event cannot be stored (the database is down a moment)
            self.sims.lost(r)  # a simulated robot is started again if it does not come back

    async def _release(self, r: RobotRuntime, phase: Phase) -> None:
        """Drop r's goal; teammates stop excluding it, and robots the budget held may go."""
        had_goal = r.team.goal is not None
        freed = await self._work(self.core.release, r.index, phase)
        if had_goal:
            for other in self.robots.values():
                if other is not r and other.link is not None:
                    await other.link.send(protocol.TeammateGoal(robot=r.name, goal=None))
        if self.status is S.RUNNING:
            for index in freed:
                self._spawn(self._assign(self._runtime(index)))

    def _runtime(self, index: int) -> RobotRuntime:
        return next(r for r in self.robots.values() if r.index == index)

    def _check_on_map(self, x_m: float, y_m: float) -> None:
        """A robot's reported position is on this mission's map, give or take the margin."""
        g = self.world.geometry
        bounds = checks.MapBounds(
            g.origin_x_m,
            g.origin_y_m,
            g.origin_x_m + g.cols * g.resolution_m,
            g.origin_y_m + g.rows * g.resolution_m,
        )
        checks.check_pose_in_map(x_m, y_m, bounds)

    def on_pose(self, r: RobotRuntime, pose: protocol.Pose) -> None:
        """Raises ProtocolError, before anything changes, for a pose off the map."""
        self._check_on_map(pose.x, pose.y)
        # A plain attribute write: the core reads a robot's pose only when it plans for
        # that robot, and a robot waiting for its goal sends no poses.
        self.core.move(r.index, pose.x, pose.y, pose.yaw)
        data = {"robot": r.name, "x": pose.x, "y": pose.y, "yaw": pose.yaw}
        self.publish({"type": "pose", "mission": self.id, "data": data})

    async def on_goal_failed(self, r: RobotRuntime, message: protocol.GoalFailed) -> None:
        """The robot's navigation gave up on its goal: release it and plan again without it."""
        if message.goal_id != r.goal_id or r.team.phase is not Phase.DRIVING:
            return  # an older goal's failure, or a goal already released (paused, lost)
        goal = r.team.goal
        freed = await self._work(self.core.fail_goal, r.index)
        data = {"goal_id": message.goal_id, "goal": goal, "reason": message.reason}
        await self.write_robot(r, "goal_failed", data)
        for other in self.robots.values():
            if goal is not None and other is not r and other.link is not None:
                await other.link.send(protocol.TeammateGoal(robot=r.name, goal=None))
        if self.status is S.RUNNING:
            for runtime in (r, *(self._runtime(i) for i in freed)):
                self._spawn(self._assign(runtime))

    async def on_panorama(self, r, link, header: protocol.PanoramaUpload, payloads) -> None:
        """Store, acknowledge and plan from an upload; a re-sent index is acknowledged again.

        Raises ProtocolError for a bad upload before anything is stored or acknowledged, and
        for any upload before the mission has started: goals come only while it runs.
        """
        if self.status is S.CREATED:
            raise protocol.ProtocolError(
                "the mission has not started: panoramas are taken only once it runs"
            )
        if header.index > r.team.captures:
            raise protocol.ProtocolError(
                f"index {header.index} skips ahead: the next index is {r.team.captures}"
            )
        self._check_on_map(header.x, header.y)
        angles, ranges = checks.check_panorama_parts(header, payloads)
        if header.scan_encoding != "f32":  # stored in one layout, whatever the robot sent
            payloads = {**payloads, "scan": protocol.encode_scan(angles, ranges)}
        if header.index < r.team.captures:

            def stored_id() -> int:
                checks.check_panorama_images(header, payloads)
                return self.records.panorama_id(r.id, header.index)

            pano_id = await self._work(stored_id)
            await link.send(protocol.Ack(index=header.index, panorama_id=pano_id))
            return
        if self.status in FINAL:
            return
        pano_id, patch, replan = await self._work(
            self._store_capture, r, header, payloads, angles, ranges
        )
        await link.send(protocol.Ack(index=header.index, panorama_id=pano_id))
        await self._share_patch(r, header.index, patch)
        reason = self.core.termination()
        if reason is not None:
            await self.finish(S.COMPLETED, reason)
            return
        if self.status is S.RUNNING:
            await self._assign(r)
            for index in replan:
                other = self._runtime(index)
                if other.link is not None:
                    self._spawn(self._assign(other))

    def _store_capture(self, r: RobotRuntime, header, payloads, angles, ranges):
        """Worker thread: decode the PNGs (ProtocolError: nothing stored), store the panorama
        and publish its event, then let the core insert it and publish the progress."""
        checks.check_panorama_images(header, payloads)
        pano_id, event = self.records.store_panorama(r.id, header, payloads, r.team.travelled_m)
        self._publish_from_worker(event)
        pose = (header.x, header.y, header.yaw)
        outcome = self.core.record_capture(r.index, pose, angles, ranges, header.z_max_m)
        self.area_m2 = self.core.free_area_m2()
        self.records.set_area(self.area_m2)
        progress = {"panorama_count": len(self.core.captures), "area_covered_m2": self.area_m2}
        self._publish_from_worker({"type": "progress", "mission": self.id, "data": progress})
        return pano_id, serialize_patch(outcome.update), outcome.replan

    async def _share_patch(self, r: RobotRuntime, index: int, patch: bytes) -> None:
        header = protocol.PatchHeader(
            robot=r.name, index=index, parts=(protocol.Part(name="patch", bytes=len(patch)),)
        )
        frame = protocol.encode_binary(header, {"patch": patch})
        sent = 0
        for other in self.robots.values():
            if other is not r and other.link is not None:
                sent += await other.link.send_bytes(frame)
        if sent:
            await self._work(self.records.add_shared_bytes, sent * len(frame), sent)

    def _plan(self, r: RobotRuntime) -> Assignment:
        """Worker thread: the core's assignment for r; its decision stored and published."""
        assignment = self.core.assign(r.index)
        if assignment.decision is not None:
            self._publish_from_worker(
                self.records.store_decision(r.id, r.name, assignment.decision)
            )
        return assignment

    async def _assign(self, r: RobotRuntime) -> None:
        """Send r the core's next goal for it, or hold it."""
        if self.status is not S.RUNNING or r.link is None or r.planning:
            return
        r.planning = True
        try:
            assignment = await self._work(self._plan, r)
        finally:
            r.planning = False
        if self.status is not S.RUNNING or r.link is None:
            if assignment.go and self.status not in FINAL:
                # Paused or lost while planning: the goal was never sent.
                phase = Phase.IDLE if r.link is not None else Phase.LOST
                await self._work(self.core.release, r.index, phase)
            return
        if not assignment.go:
            await r.link.send(protocol.Hold(reason=assignment.hold_reason))
            reason = self.core.termination()
            if reason is not None:
                await self.finish(S.COMPLETED, reason)
            return
        r.goal_id += 1
        x, y = assignment.goal_xy
        path = tuple((float(px), float(py)) for px, py in np.asarray(assignment.path_xy))
        await r.link.send(protocol.Goal(goal_id=r.goal_id, x=x, y=y, path=path))
        if assignment.decision is not None:
            for other in self.robots.values():
                if other is not r and other.link is not None:
                    await other.link.send(protocol.TeammateGoal(robot=r.name, goal=(x, y)))
