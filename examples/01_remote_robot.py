"""01: connect a robot to a Vantage server with the robot client.

A real robot replaces SimulatedDriver by a RobotDriver that drives its base along the path
and returns a stitched panorama with its planning scan. Here the robot is simulated in
the mission's world, but it runs in its own process like a real one.

    vantage serve &
    curl -s -XPOST localhost:8000/api/missions -H 'content-type: application/json' \
      -d '{"name": "demo", "world": "lab", "planner": "angle",
           "robots": [{"name": "field", "kind": "remote"}], "panorama_width": 512,
           "max_panoramas": 5}'            # note robots[0].token
    curl -s -XPOST localhost:8000/api/missions/1/start
    python examples/01_remote_robot.py --token TOKEN
"""

from __future__ import annotations

import argparse
import asyncio
import logging

from server.robots.client import RobotClient, RobotDriver, SimulatedDriver
from server.worlds.world import load_world


def make_driver(world_name: str, panorama_width: int) -> RobotDriver:
    return SimulatedDriver(load_world(world_name), panorama_width, time_scale=0.1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="ws://127.0.0.1:8000/api/robots/connect")
    parser.add_argument("--token", required=True)
    parser.add_argument("--world", default="lab")
    parser.add_argument("--panorama-width", type=int, default=512)
    parser.add_argument("--api-key")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO)
    client = RobotClient(
        args.server,
        args.token,
        make_driver(args.world, args.panorama_width),
        api_key=args.api_key,
        name="field",
    )
    reason = asyncio.run(client.run())
    print(
        f"stopped: {reason}; {len(client.acked)} panoramas acknowledged, "
        f"{client.patches_received} teammate patches received"
    )


if __name__ == "__main__":
    main()
