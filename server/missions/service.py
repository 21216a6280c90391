"""The server's missions: creation checks, live runners, operator actions and recovery."""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass, field
from functools import cached_property

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from server.missions.live import LiveMission
from server.missions.states import FINAL, MissionStatus, check_action
from server.missions.worlds_catalog import WorldCatalog
from server.settings import Settings
from server.storage import crud
from server.storage.blobs import BlobStore
from server.storage.models import Mission

log = logging.getLogger("vantage.missions")
S = MissionStatus


@dataclass
class EventBus:
    """Operator event streams: bounded queues per subscriber, on the event loop's thread."""

    queue_size: int = 1000
    subscribers: dict[int, set[asyncio.Queue]] = field(default_factory=dict)

    def subscribe(self, mission_id: int) -> asyncio.Queue:
        queue: asyncio.Queue = asyncio.Queue(self.queue_size)
        self.subscribers.setdefault(mission_id, set()).add(queue)
        return queue

    def unsubscribe(self, mission_id: int, queue: asyncio.Queue) -> None:
        self.subscribers.get(mission_id, set()).discard(queue)

    def count(self) -> int:
        return sum(len(q) for q in self.subscribers.values())

    def publish(self, mission_id: int, event: dict) -> None:
        for queue in self.subscribers.get(mission_id, ()):
            if queue.full():  # a slow operator loses the oldest events, not the server
                queue.get_nowait()
            queue.put_nowait(event)


class MissionService:
    """Owns the LiveMission of every mission that is running or has robots connected."""

    def __init__(self, settings: Settings, sessions: sessionmaker[Session], blobs: BlobStore):
        self.settings = settings
        self.sessions = sessions
        self.blobs = blobs
        self.catalog = WorldCatalog(sessions, blobs)
        self.bus = EventBus()
        self.runners: dict[int, LiveMission] = {}
        self._locks: dict[int, asyncio.Lock] = {}
        self.robot_url = ""

    def set_address(self, host: str, port: int) -> None:
        connect = "127.0.0.1" if host in ("0.0.0.0", "", "localhost") else host
        if ":" in connect:
            connect = "[::1]" if host == "::" else f"[{connect}]"
        self.robot_url = f"ws://{connect}:{port}/api/robots/connect"

    def lock(self, mission_id: int) -> asyncio.Lock:
        return self._locks.setdefault(mission_id, asyncio.Lock())

    def recover(self) -> int:
        """After a crash or restart: running missions come back paused, stopping ones stopped."""
        changed = 0
        with self.sessions() as session:
            for mission in session.scalars(
                select(Mission).where(Mission.status.in_(["running", "stopping"]))
            ):
                target = S.PAUSED if mission.status == "running" else S.STOPPED
                mission.status = target.value
                if target is S.STOPPED:
                    mission.termination = mission.termination or "operator stop"
                for robot in mission.robots:
                    robot.state = "offline"
                crud.add_event(
                    session,
                    mission_id=mission.id,
                    kind="status",
                    data={"status": target.value, "reason": "server restarted"},
                )
                changed += 1
            session.commit()
        return changed

    async def runner(self, mission_id: int) -> LiveMission:
        runner = self.runners.get(mission_id)
        if runner is None:
            runner = LiveMission(self, mission_id)
            await runner.open()
            if runner.status in FINAL:
                runner.executor.shutdown(wait=False)
                return runner
            self.runners[mission_id] = runner
        return runner

    def forget(self, runner: LiveMission) -> None:
        if self.runners.get(runner.id) is runner:
            del self.runners[runner.id]
        runner.executor.shutdown(wait=False)

    async def act(self, mission_id: int, action: str) -> None:
        """Operator action; raises LookupError (404) or IllegalTransitionError (409)."""
        async with self.lock(mission_id):
            runner = self.runners.get(mission_id)
            if runner is None:
                status = await asyncio.to_thread(self._status, mission_id)
                check_action(status, action)
                runner = await self.runner(mission_id)
            await runner.act(action)

    def _status(self, mission_id: int) -> str:
        with self.sessions() as session:
            mission = crud.get_mission(session, mission_id=mission_id)
            if mission is None:
                raise LookupError(f"no mission {mission_id}")
            return mission.status

    def live_robots(self, mission_id: int) -> dict[str, dict] | None:
        runner = self.runners.get(mission_id)
        if runner is None:
            return None
        return {r.name: r.public() for r in runner.robots.values()}

    @cached_property
    def knowledge(self):
        """The viewer's grids and reward maps of these missions, rebuilt from storage."""
        from server.viewer.knowledge import MissionKnowledge

        return MissionKnowledge(self)

    @cached_property
    def archive_sizes(self):
        """Archive sizes for the console's download button (exact once a mission is over)."""
        from server.viewer.downloads import ArchiveSizes

        return ArchiveSizes(self)

    async def shutdown(self) -> None:
        for runner in list(self.runners.values()):
            await runner.shutdown()
        self.runners.clear()

    @staticmethod
    def is_final(status: str) -> bool:
        return S(status) in FINAL
