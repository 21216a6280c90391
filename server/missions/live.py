"""Live missions on the server: the team grid, the planners and the robots' connections.

One LiveMission per active mission. Grid updates, planning and database writes run in the
mission's own worker thread (a one-thread executor, so they are serialised without locks
and the event loop stays free); the coroutines here only route messages. Every robot's
grid would equal the team grid, since the server forwards every patch to every robot, so
the server keeps one grid and one planner (one reward cache) for the team.
"""

from __future__ import annotations

import asyncio
import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from server.explore.geometry import FREE
from server.explore.grid import AngleGrid
from server.explore.patches import serialize_patch
from server.explore.planners import Decision, PlannerOptions, PlanRequest
from server.explore.registry import grid_layers, make_planner
from server.missions.states import FINAL, MissionStatus, check_action, check_transition
from server.robots import protocol
from server.robots.fleet import RobotLink
from server.storage import crud
from server.storage.models import Decision as DecisionRow
from server.storage.models import Mission
from server.storage.models import Panorama as PanoramaRow
from server.storage.models import Robot as RobotRow

log = logging.getLogger("vantage.missions")
S = MissionStatus
BUDGET_REACHED = "panorama budget reached"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass
class RobotRuntime:
    """What the server knows of one robot right now (the database has the durable part)."""

    id: int
    index: int
    name: str
    kind: str
    x: float
    y: float
    yaw: float
    next_index: int
    travelled_m: float
    state: str = "offline"
    """offline, idle, driving, done (its planner stopped), lost, stopped."""
    goal: tuple[float, float] | None = None
    goal_id: int = 0
    link: RobotLink | None = None
    planning: bool = False
    sim_task: asyncio.Task | None = None

    def public(self) -> dict:
        return {
            "name": self.name,
            "index": self.index,
            "kind": self.kind,
            "state": self.state,
            "pose": {"x": self.x, "y": self.y, "yaw": self.yaw},
            "goal": None if self.goal is None else list(self.goal),
            "panoramas": self.next_index,
            "travelled_m": round(self.travelled_m, 3),
        }


def path_length_m(path_xy: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path_xy, axis=0).T))) if len(path_xy) > 1 else 0.0


class LiveMission:
    """A mission with its grid in memory, its robots' links and its sim robot tasks."""

    def __init__(self, service, mission_id: int):
        self.service = service
        self.id = mission_id
        self.executor = ThreadPoolExecutor(1, thread_name_prefix=f"mission-{mission_id}")
        self.robots: dict[int, RobotRuntime] = {}
        self.captures: list[tuple[float, float]] = []
        self.status = S.CREATED
        self._tasks: set[asyncio.Task] = set()

    # -- worker-thread helpers ------------------------------------------------------------

    async def _db(self, fn, *args):
        return await asyncio.get_running_loop().run_in_executor(self.executor, fn, *args)

    def _load(self) -> None:
        """Read the mission and rebuild the grid from every stored scan, in capture order."""
        with self.service.sessions() as session:
            mission = crud.get_mission(session, mission_id=self.id)
            self.status = S(mission.status)
            self.planner_name = mission.planner
            self.max_panoramas = mission.max_panoramas
            self.panorama_width = mission.panorama_width
            self.started_at = mission.started_at
            self.world = self.service.catalog.get(mission.world)
            self.options = PlannerOptions()
            self.grid = AngleGrid(self.world.geometry, grid_layers(mission.planner))
            for row in crud.list_panoramas(session, mission_id=self.id):
                angles, ranges = crud.scan_arrays(row)
                self.grid.apply(
                    self.grid.panorama_update(row.x, row.y, row.yaw, angles, ranges, row.z_max_m)
                )
                self.captures.append((row.x, row.y))
            self.area_m2 = self._free_area_m2()
            counts = crud.panorama_counts(session, mission_id=self.id)
            for r in mission.robots:
                self.robots[r.id] = RobotRuntime(
                    r.id,
                    r.index,
                    r.name,
                    r.kind,
                    r.x,
                    r.y,
                    r.yaw,
                    counts.get(r.id, 0),
                    r.travelled_m,
                    "offline" if r.state != "stopped" else "stopped",
                )
        # Every robot plans on the same grid, so one planner (one reward cache) serves them
        # all; the mission's single worker thread serialises its use.
        self.planner = make_planner(self.planner_name, self.options)

    def _event(self, session, kind: str, data: dict):
        return crud.add_event(session, mission_id=self.id, kind=kind, data=data)

    def _write_status(self, target: MissionStatus, termination: str | None) -> dict:
        with self.service.sessions() as session:
            mission = session.get(Mission, self.id)
            check_transition(mission.status, target)
            mission.status = target.value
            now = datetime.now(UTC)
            if target is S.RUNNING and mission.started_at is None:
                mission.started_at = now
            if target in FINAL:
                mission.finished_at = now
                mission.termination = termination
                for robot in mission.robots:
                    robot.state = "stopped"
            event = self._event(session, "status", {"status": target.value, "reason": termination})
            session.commit()
            self.started_at = mission.started_at
            return crud.event_dict(event)

    def _write_robot(self, r: RobotRuntime, kind: str, data: dict, token_sha256=None) -> dict:
        with self.service.sessions() as session:
            row = session.get(RobotRow, r.id)
            row.state, row.x, row.y, row.yaw = r.state, r.x, r.y, r.yaw
            if token_sha256:
                row.token_sha256 = token_sha256
            event = self._event(session, kind, {"robot": r.name, **data})
            session.commit()
            return crud.event_dict(event)

    def _store_panorama(self, r, header, payloads, angles, ranges) -> tuple[int, bytes, dict]:
        blobs = self.service.blobs
        color_sha, depth_sha = blobs.put(payloads["color"]), blobs.put(payloads["depth"])
        now = datetime.now(UTC)
        started = self.started_at or now
        if started.tzinfo is None:
            started = started.replace(tzinfo=UTC)
        t = (now - started).total_seconds()
        meta = {
            "vertical_fov_deg": header.vertical_fov_deg,
            "camera_height_m": header.camera_height_m,
            "depth_scale": 1000,
            "depth_kind": "range",
        }
        with self.service.sessions() as session:
            row = PanoramaRow(
                mission_id=self.id,
                robot_id=r.id,
                index=header.index,
                x=header.x,
                y=header.y,
                yaw=header.yaw,
                t=t,
                width=header.width,
                height=header.height,
                meta=meta,
                color_sha256=color_sha,
                depth_sha256=depth_sha,
                color_bytes=len(payloads["color"]),
                depth_bytes=len(payloads["depth"]),
                scan=payloads["scan"],
                z_max_m=header.z_max_m,
            )
            session.add(row)
            robot = session.get(RobotRow, r.id)
            robot.x, robot.y, robot.yaw, robot.state = header.x, header.y, header.yaw, "idle"
            robot.travelled_m = r.travelled_m
            session.flush()
            data = {
                "id": row.id,
                "robot": r.name,
                "index": header.index,
                "x": header.x,
                "y": header.y,
                "yaw": header.yaw,
                "t": round(t, 3),
                "width": header.width,
                "height": header.height,
            }
            event = self._event(session, "panorama", data)
            session.commit()
            pano_id, event_data = row.id, crud.event_dict(event)
        update = self.grid.panorama_update(
            header.x, header.y, header.yaw, angles, ranges, header.z_max_m
        )
        changed = self.grid.apply(update)
        self.planner.observe(changed)
        self.captures.append((header.x, header.y))
        self.area_m2 = self._free_area_m2()
        with self.service.sessions() as session:
            session.get(Mission, self.id).area_covered_m2 = self.area_m2
            session.commit()
        return pano_id, serialize_patch(update), event_data

    def _free_area_m2(self) -> float:
        """Free area of the team map."""
        free = np.count_nonzero(self.grid.collapsed() == FREE)
        return round(free * self.world.geometry.resolution_m**2, 2)

    def _plan_and_store(self, r: RobotRuntime, others) -> tuple[Decision, dict]:
        request = PlanRequest(self.grid, (r.x, r.y), others, tuple(self.captures), r.index)
        decision = self.planner.plan(request)
        record = decision.to_dict()
        with self.service.sessions() as session:
            goal = decision.goal_xy
            session.add(
                DecisionRow(
                    mission_id=self.id,
                    robot_id=r.id,
                    record=record,
                    goal_x=None if goal is None else goal[0],
                    goal_y=None if goal is None else goal[1],
                    termination=decision.termination,
                )
            )
            summary = {
                "robot": r.name,
                "goal": record["goal"],
                "reward": record["reward"],
                "cost": record["cost"],
                "termination": decision.termination,
                "candidates": record["candidates"][:3],
            }
            event = self._event(session, "decision", summary)
            session.commit()
            return decision, crud.event_dict(event)

    def _add_bytes(self, shared: int, messages: int) -> None:
        with self.service.sessions() as session:
            mission = session.get(Mission, self.id)
            mission.bytes_shared += shared
            mission.messages_shared += messages
            session.commit()

    # -- lifecycle ------------------------------------------------------------------------

    async def open(self) -> None:
        await self._db(self._load)

    def publish(self, event: dict) -> None:
        self.service.bus.publish(self.id, event)

    async def _set_status(self, target: MissionStatus, termination: str | None = None) -> None:
        event = await self._db(self._write_status, target, termination)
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
        if self.status not in FINAL:
            self._spawn(self.finish(S.FAILED, f"internal error: {exc}"))

    async def act(self, action: str) -> None:
        """An operator's start, pause, resume or stop (IllegalTransitionError -> 409)."""
        target = check_action(self.status.value, action)
        if action in ("start", "resume"):
            await self._set_status(target)
            await self._spawn_sims()
            for r in self.robots.values():
                if r.link is not None and r.state in ("idle", "done"):
                    self._spawn(self._assign(r))
        elif action == "pause":
            await self._set_status(target)
            for r in self.robots.values():
                if r.link is not None:
                    await self._release_goal(r)
                    r.state = "idle"
                    await r.link.send(protocol.Hold(reason="mission paused"))
        else:
            await self.finish(S.STOPPED, "operator stop")

    async def finish(self, final: MissionStatus, reason: str) -> None:
        if self.status in FINAL:
            return
        if final is S.STOPPED and self.status is not S.STOPPING:
            if self.status is S.CREATED:
                await self._set_status(S.STOPPED, reason)
                final = None
            else:
                await self._set_status(S.STOPPING, reason)
        if final is not None:
            await self._set_status(final, reason)
        for r in self.robots.values():
            r.state, r.goal = "stopped", None
            if r.link is not None:
                await r.link.send(protocol.Stop(reason=reason))
                await r.link.close(protocol.CLOSE_NORMAL, reason)
        await self._cancel_sims()
        self.executor.submit(self._prebuild_archive)
        self.service.forget(self)

    def _prebuild_archive(self) -> None:
        """Build the archive's map and point cloud now, so downloads only stream."""
        from server.missions.export import ensure_derived

        try:
            with self.service.sessions() as session:
                mission = crud.get_mission(session, mission_id=self.id)
                panoramas = crud.list_panoramas(session, mission_id=self.id)
                session.expunge_all()
            ensure_derived(self.service, mission, panoramas)
        except Exception:
            log.exception("mission %s: could not prebuild its archive", self.id)

    async def shutdown(self) -> None:
        """Server shutdown: robots are told to reconnect; everything acknowledged is stored."""
        for r in self.robots.values():
            if r.link is not None:
                await r.link.close(protocol.CLOSE_RECONNECT, "server restarting")
        await self._cancel_sims()
        self.executor.shutdown(wait=True)

    async def _cancel_sims(self) -> None:
        tasks = [r.sim_task for r in self.robots.values() if r.sim_task is not None]
        for task in tasks:
            task.cancel()
        for r in self.robots.values():
            r.sim_task = None
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _spawn_sims(self) -> None:
        from server.robots.client import run_simulated_robot, run_simulated_robot_process
        from server.worlds.builtin import BUILTIN_WORLDS

        settings = self.service.settings
        as_process = settings.sim_robot_processes and self.world.name in BUILTIN_WORLDS

        for r in self.robots.values():
            if r.kind != "sim" or r.link is not None:
                continue
            if r.sim_task is not None and not r.sim_task.done():
                continue
            token = crud.new_token()
            event = await self._db(
                self._write_robot, r, "robot_token", {"kind": "sim"}, crud.hash_token(token)
            )
            self.publish(event)
            runner = run_simulated_robot_process if as_process else run_simulated_robot
            world = self.world.name if as_process else self.world
            r.sim_task = asyncio.create_task(
                runner(
                    self.service.robot_url,
                    token,
                    world,
                    self.panorama_width,
                    settings,
                    name=f"{self.id}/{r.name}",
                )
            )

    # -- robots ---------------------------------------------------------------------------

    async def attach(self, robot_id: int, link: RobotLink) -> RobotRuntime | None:
        """Make link robot_id's connection; None (and the link closed) if the mission is over."""
        if self.status in FINAL:
            await link.send(protocol.Stop(reason=f"mission is {self.status.value}"))
            await link.close(protocol.CLOSE_NORMAL, f"mission is {self.status.value}")
            return None
        r = self.robots[robot_id]
        if r.link is not None and r.link is not link:
            await r.link.close(protocol.CLOSE_REPLACED, "replaced by a newer connection")
        r.link = link
        r.state = "idle"
        link.activate()
        settings = self.service.settings
        await link.send(
            protocol.Welcome(
                mission=self.id,
                robot=r.name,
                robot_index=r.index,
                world=self.world.name,
                pose=(r.x, r.y, r.yaw),
                next_index=r.next_index,
                panorama_width=self.panorama_width,
                heartbeat_seconds=settings.heartbeat_seconds,
                max_message_bytes=settings.max_ws_message_bytes,
            )
        )
        for other in self.robots.values():
            if other is not r and other.goal is not None:
                await link.send(protocol.TeammateGoal(robot=other.name, goal=other.goal))
        self.publish(await self._db(self._write_robot, r, "robot_connected", {}))
        if self.status is S.RUNNING:
            self._spawn(self._assign(r))
        return r

    async def detach(self, r: RobotRuntime, link: RobotLink) -> None:
        if r.link is not link:
            return
        r.link = None
        if self.status in FINAL:
            return
        await self._release_goal(r)
        r.state = "lost"
        self.publish(await self._db(self._write_robot, r, "robot_lost", {}))

    async def _release_goal(self, r: RobotRuntime) -> None:
        if r.goal is None:
            return
        r.goal = None
        for other in self.robots.values():
            if other is not r and other.link is not None:
                await other.link.send(protocol.TeammateGoal(robot=r.name, goal=None))

    def on_pose(self, r: RobotRuntime, pose: protocol.Pose) -> None:
        r.x, r.y, r.yaw = pose.x, pose.y, pose.yaw
        self.publish(
            {
                "type": "pose",
                "mission": self.id,
                "data": {"robot": r.name, "x": pose.x, "y": pose.y, "yaw": pose.yaw},
            }
        )

    async def on_panorama(self, r, link, header: protocol.PanoramaUpload, payloads) -> None:
        if header.index < r.next_index:
            pano_id = await self._db(self._find_panorama, r.id, header.index)
            await link.send(protocol.Ack(index=header.index, panorama_id=pano_id))
            return
        if header.index > r.next_index:
            raise protocol.ProtocolError(f"panorama index {header.index}, expected {r.next_index}")
        if self.status in FINAL:
            return
        if sorted(payloads) != ["color", "depth", "scan"]:
            raise protocol.ProtocolError("a panorama needs parts color, depth and scan")
        for part in ("color", "depth"):
            if not payloads[part].startswith(PNG_MAGIC):
                raise protocol.ProtocolError(f"panorama part {part} is not a PNG")
        angles, ranges = protocol.decode_scan(payloads["scan"])
        pano_id, patch, event = await self._db(
            self._store_panorama, r, header, payloads, angles, ranges
        )
        r.next_index = header.index + 1
        r.x, r.y, r.yaw = header.x, header.y, header.yaw
        r.goal, r.state = None, "idle"
        await link.send(protocol.Ack(index=header.index, panorama_id=pano_id))
        self.publish(event)
        self.publish(
            {
                "type": "progress",
                "mission": self.id,
                "data": {
                    "panorama_count": len(self.captures),
                    "area_covered_m2": self.area_m2,
                },
            }
        )
        await self._share_patch(r, header.index, patch)
        if self.max_panoramas is not None and len(self.captures) >= self.max_panoramas:
            await self.finish(S.COMPLETED, BUDGET_REACHED)
            return
        if self.status is S.RUNNING:
            await self._assign(r)
            for other in self.robots.values():
                if other is not r and other.state == "done" and other.link is not None:
                    self._spawn(self._assign(other))

    def _find_panorama(self, robot_id: int, index: int) -> int:
        with self.service.sessions() as session:
            from sqlalchemy import select

            return session.scalar(
                select(PanoramaRow.id).where(
                    PanoramaRow.robot_id == robot_id, PanoramaRow.index == index
                )
            )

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
            await self._db(self._add_bytes, sent * len(frame), sent)

    async def _assign(self, r: RobotRuntime) -> None:
        """Plan r's next goal and send it, or hold it when there is nothing left for it."""
        if self.status is not S.RUNNING or r.link is None or r.planning:
            return
        driving = sum(
            o.state == "driving" or o.planning for o in self.robots.values() if o is not r
        )
        if self.max_panoramas is not None and len(self.captures) + driving >= self.max_panoramas:
            r.state = "idle"
            await r.link.send(protocol.Hold(reason=BUDGET_REACHED))
            return
        if r.next_index == 0:
            # The first panorama is taken where the robot stands.
            r.goal_id += 1
            r.goal, r.state = (r.x, r.y), "driving"
            await r.link.send(protocol.Goal(goal_id=r.goal_id, x=r.x, y=r.y, path=((r.x, r.y),)))
            return
        others = tuple(
            o.goal for o in self.robots.values() if o is not r and o.goal and o.link is not None
        )
        r.planning = True
        try:
            decision, event = await self._db(self._plan_and_store, r, others)
        finally:
            r.planning = False
        self.publish(event)
        if self.status is not S.RUNNING or r.link is None:
            return
        if decision.goal_xy is None:
            r.state, r.goal = "done", None
            await r.link.send(protocol.Hold(reason=decision.termination or "planner stopped"))
            await self._complete_if_idle()
            return
        path = decision.path_xy
        r.travelled_m += path_length_m(path)
        r.goal_id += 1
        r.goal, r.state = tuple(decision.goal_xy), "driving"
        await r.link.send(
            protocol.Goal(
                goal_id=r.goal_id,
                x=r.goal[0],
                y=r.goal[1],
                path=tuple((float(x), float(y)) for x, y in np.round(path, 4)),
            )
        )
        for other in self.robots.values():
            if other is not r and other.link is not None:
                await other.link.send(protocol.TeammateGoal(robot=r.name, goal=r.goal))

    async def _complete_if_idle(self) -> None:
        connected = [o for o in self.robots.values() if o.link is not None]
        if connected and all(o.state == "done" for o in connected):
            reasons = await self._db(self._last_terminations)
            await self.finish(S.COMPLETED, "; ".join(reasons) or "every robot has stopped")

    def _last_terminations(self) -> list[str]:
        with self.service.sessions() as session:
            rows = crud.list_decisions(session, mission_id=self.id)
        last = {}
        for row in rows:
            last[row.robot_id] = row.termination
        return sorted({t for t in last.values() if t})
