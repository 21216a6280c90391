"""The server's missions: creation checks, live runners, operator actions and recovery."""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass, field

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from server.missions.archive_sizes import ArchiveSizes
from server.missions.knowledge import MissionKnowledge, RewardMap
from server.missions.live import LiveMission
from server.missions.quality_map import QualityMaps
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
        self.catalog = WorldCatalog(sessions, blobs, settings.world_cache_bytes)
        self.bus = EventBus()
        self.runners: dict[int, LiveMission] = {}
        self._locks: dict[int, asyncio.Lock] = {}
        self.robot_url = ""
        self.knowledge = MissionKnowledge(self)
        """Grids and reward maps for the console and the viewer, rebuilt from storage."""
        self.archive_sizes = ArchiveSizes(self)
        """Archive sizes for the download buttons (exact once a mission is over)."""
        self.quality = QualityMaps(self)
        """The live image-quality map of each mission's known walls (quality_map.py)."""

    def set_address(self, host: str, port: int) -> None:
        connect = "127.0.0.1" if host in ("0.0.0.0", "", "localhost") else host
        if ":" in connect:
            connect = "[::1]" if host == "::" else f"[{connect}]"
        self.robot_url = f"ws://{connect}:{port}/api/robots/connect"

    def lock(self, mission_id: int) -> asyncio.Lock:
        return self._locks.setdefault(mission_id, asyncio.Lock())

    def recover(self) -> int:
        """After a crash or restart: running missions come back paused, stopping ones stopped,
        and no robot of an unfinished mission reads as connected; how many missions changed."""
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
            # Robots of missions that were not running were connected to a server that is
            # gone too (a paused mission keeps its remote robots connected).
            for mission in session.scalars(
                select(Mission).where(Mission.status.in_(["created", "paused"]))
            ):
                for robot in mission.robots:
                    robot.state = "offline"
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

    async def act(self, mission_id: int, action: str) -> str:
        """Operator action; the mission's status after it. Raises LookupError (404) or
        IllegalTransitionError (409)."""
        async with self.lock(mission_id):
            runner = self.runners.get(mission_id)
            if runner is None:
                status = await asyncio.to_thread(self.status, mission_id)
                check_action(status, action)
                runner = await self.runner(mission_id)
            await runner.act(action)
            return runner.status.value

    def status(self, mission_id: int) -> str:
        """The stored status; LookupError for an unknown mission."""
        with self.sessions() as session:
            mission = crud.get_mission(session, mission_id=mission_id)
            if mission is None:
                raise LookupError(f"no mission {mission_id}")
            return mission.status

    def live_count(self) -> int:
        return len(self.runners)

    def live_robots(self, mission_id: int) -> dict[str, dict] | None:
        runner = self.runners.get(mission_id)
        if runner is None:
            return None
        return {r.name: r.public() for r in runner.robots.values()}

    def mission_grid(self, mission_id: int, layers: int = 4):
        """(a copy of the team grid with `layers` layers, its panoramas); blocking."""
        return self.knowledge.grid(mission_id, layers)

    def reward_map(self, mission_id: int, grid: str) -> RewardMap | None:
        """The reward surface of the mission's team grid; blocking, LookupError if missing."""
        return self.knowledge.reward_map(mission_id, grid)

    def archive_size(self, mission_id: int) -> dict:
        """{"bytes": int, "exact": bool}; blocking, LookupError if missing."""
        return self.archive_sizes.size(mission_id)

    async def shutdown(self) -> None:
        for runner in list(self.runners.values()):
            await runner.shutdown()
        self.runners.clear()

    @staticmethod
    def is_final(status: str) -> bool:
        return S(status) in FINAL
