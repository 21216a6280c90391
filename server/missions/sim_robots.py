"""A live mission's `kind: sim` robots, which the server runs itself.

Each is the ordinary robot client with a simulated driver, speaking the protocol like any
robot: an asyncio task, or on a built-in world a niced `vantage robot --sim` process (its
own GIL and core, so rendering frames does not slow the API).

A simulated robot connects with a token of its own, known only to this server process, so
the token the API returned for it stays valid: an operator may connect the robot by hand.
A simulated robot that is lost (its process died, or gave up) while the mission runs is
started again, at most MAX_RESTARTS times per robot.
"""

from __future__ import annotations

import asyncio
import hmac
import logging

from server.missions.core import Phase
from server.missions.states import MissionStatus
from server.robots.client import run_simulated_robot, run_simulated_robot_process
from server.storage import crud
from server.worlds.builtin import BUILTIN_WORLDS

log = logging.getLogger("vantage.missions")
MAX_RESTARTS = 3
"""Restarts per simulated robot and mission runner: a robot that keeps dying is a fault to
look at (its events and the server log say why), not one to hide by looping."""
RESTART_DELAY_S = 1.0


class SimRobots:
    """Starts, restarts and cancels the simulated robots of one live mission."""

    def __init__(self, mission, seed: int):
        self.mission = mission
        self.seed = seed
        """Robot k's depth noise is seeded by seed + k."""
        self.tasks: dict[int, asyncio.Task] = {}
        self.restarts: dict[int, int] = {}
        self._token_sha256: dict[int, str] = {}
        self._restarting: set[asyncio.Task] = set()
        self._closed = False

    def robot_for(self, token: str) -> int | None:
        """The robot id whose server-side token this is, or None."""
        digest = crud.hash_token(token)
        for robot_id, known in self._token_sha256.items():
            if hmac.compare_digest(known, digest):
                return robot_id
        return None

    async def spawn(self) -> None:
        """Start every simulated robot that is neither connected nor already starting."""
        self._closed = False
        for r in self.mission.robots.values():
            if r.kind == "sim" and r.link is None and not self._alive(r.id):
                self._start(r)

    def _alive(self, robot_id: int) -> bool:
        task = self.tasks.get(robot_id)
        return task is not None and not task.done()

    def _start(self, r) -> None:
        mission = self.mission
        settings = mission.service.settings
        world = mission.world
        as_process = settings.sim_robot_processes and world.name in BUILTIN_WORLDS
        runner = run_simulated_robot_process if as_process else run_simulated_robot
        token = crud.new_token()
        self._token_sha256[r.id] = crud.hash_token(token)
        task = asyncio.create_task(
            runner(
                mission.service.robot_url,
                token,
                world.name if as_process else world,
                mission.panorama_width,
                settings,
                name=f"{mission.id}/{r.name}",
                seed=self.seed + r.index,
            )
        )
        task.add_done_callback(lambda done, r=r: self._ended(r, done))
        self.tasks[r.id] = task

    def _ended(self, r, task: asyncio.Task) -> None:
        if task.cancelled() or self._closed:
            return
        outcome = repr(task.exception()) if task.exception() else task.result()
        log.info("mission %s: simulated robot %s ended: %s", self.mission.id, r.name, outcome)
        self.lost(r, f"its client ended: {outcome}")

    def lost(self, r, why: str = "connection lost") -> None:
        """Start r again after a moment, if the mission still runs without it."""
        if self._closed or r.kind != "sim":
            return
        task = asyncio.get_running_loop().create_task(self._restart(r, why))
        self._restarting.add(task)
        task.add_done_callback(self._restarting.discard)

    async def _restart(self, r, why: str) -> None:
        await asyncio.sleep(RESTART_DELAY_S)
        mission = self.mission
        if self._closed or mission.status is not MissionStatus.RUNNING or r.link is not None:
            return
        if self._alive(r.id) or r.team.phase is Phase.STOPPED:
            return
        done = self.restarts.get(r.id, 0)
        if done >= MAX_RESTARTS:
            if done == MAX_RESTARTS:  # say it once
                self.restarts[r.id] = done + 1
                log.warning("mission %s: %s not restarted again (%s)", mission.id, r.name, why)
                await mission.write_robot(r, "robot_restart_limit", {"restarts": done, "why": why})
            return
        self.restarts[r.id] = done + 1
        self._start(r)  # before any await: a second _restart for r must see it alive
        log.warning(
            "mission %s: restarting %s (%d of %d): %s",
            mission.id,
            r.name,
            done + 1,
            MAX_RESTARTS,
            why,
        )
        await mission.write_robot(
            r, "robot_restarted", {"restart": done + 1, "of": MAX_RESTARTS, "why": why}
        )

    async def cancel(self) -> None:
        self._closed = True
        for task in list(self._restarting):
            task.cancel()
        tasks = list(self.tasks.values())
        self.tasks.clear()
        self._token_sha256.clear()
        for task in tasks:
            task.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
