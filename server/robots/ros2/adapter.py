"""`vantage robot --ros2`: the Vantage robot protocol on one side, ROS 2 over Zenoh on the other.

The robot client (server/robots/client.py) speaks to the server; Nav2Driver speaks to the
robot. This module opens the Zenoh session (waiting, with backoff, for a router that is not
up yet), says when the router is lost and back, and closes everything on the way out.
"""

from __future__ import annotations

import asyncio
import logging

from server.robots.client import RobotClient
from server.robots.ros2.config import Ros2Config
from server.robots.ros2.driver import Nav2Driver
from server.robots.ros2.link import ZenohLink

log = logging.getLogger("vantage.ros2")
WATCH_PERIOD_S = 0.25


async def watch_link(link: ZenohLink) -> None:
    """One line when the router is lost and one when it is back (Zenoh reconnects itself)."""
    up = True
    while True:
        await asyncio.sleep(WATCH_PERIOD_S)
        now = link.connected()
        if now != up:
            if now:
                log.warning("the Zenoh router at %s is back", link.endpoint)
            else:
                log.warning("lost the Zenoh router at %s; Zenoh is reconnecting", link.endpoint)
            up = now


async def run_adapter(
    endpoint: str,
    server_url: str,
    token: str,
    config: Ros2Config,
    panorama_width: int,
    api_key: str | None = None,
    name: str = "ros2",
) -> str:
    """Serve one mission; returns the server's stop reason."""
    link = ZenohLink(endpoint, config.zenoh.mode)
    await link.open_with_retry(config.retry.initial_s, config.retry.max_s)
    log.info("Zenoh session open to %s", endpoint)
    driver = Nav2Driver(link, config, panorama_width)
    driver.attach()
    watcher = asyncio.create_task(watch_link(link))
    client = RobotClient(server_url, token, driver, api_key=api_key, name=name)
    try:
        return await client.run()
    finally:
        watcher.cancel()
        await asyncio.to_thread(link.close)
