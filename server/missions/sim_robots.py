"""A live mission's `kind: sim` robots, which the server runs itself.

Each is the ordinary robot client with a simulated driver, speaking the protocol like any
robot: an asyncio task, or on a built-in world a niced `vantage robot --sim` process (its
own GIL and core, so rendering frames does not slow the API).
"""

from __future__ import annotations

import asyncio

from server.robots.client import run_simulated_robot, run_simulated_robot_process
from server.storage import crud
from server.worlds.builtin import BUILTIN_WORLDS


class SimRobots:
    """Starts and cancels the simulated robots of one live mission."""

    def __init__(self, mission, seed: int):
        self.mission = mission
        self.seed = seed
        """Robot k's depth noise is seeded by seed + k."""
        self.tasks: dict[int, asyncio.Task] = {}

    async def spawn(self) -> None:
        """Start every simulated robot that is neither connected nor already starting; each
        gets a fresh token (the database keeps its hash)."""
        mission = self.mission
        settings = mission.service.settings
        world = mission.world
        as_process = settings.sim_robot_processes and world.name in BUILTIN_WORLDS
        runner = run_simulated_robot_process if as_process else run_simulated_robot
        for r in mission.robots.values():
            if r.kind != "sim" or r.link is not None:
                continue
            task = self.tasks.get(r.id)
            if task is not None and not task.done():
                continue
            token = crud.new_token()
            await mission.write_robot(r, "robot_token", {"kind": "sim"}, crud.hash_token(token))
            self.tasks[r.id] = asyncio.create_task(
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

    async def cancel(self) -> None:
        tasks = list(self.tasks.values())
        self.tasks.clear()
        for task in tasks:
            task.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
