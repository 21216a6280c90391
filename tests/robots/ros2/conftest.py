"""Fixtures for the ROS 2 adapter: the lab world and a Nav2 stand-in on a free loopback port."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "api"))

from live_server import ServerProcess, free_port
from nav2_standin import Nav2StandIn

from server.worlds.world import load_world


@pytest.fixture(scope="session")
def lab():
    return load_world("lab")


@pytest.fixture(scope="session")
def vantage_server(tmp_path_factory):
    """One real `vantage serve` for the files here (each test makes its own mission)."""
    server = ServerProcess(tmp_path_factory.mktemp("ros2") / "data").start()
    yield server
    server.stop()


@pytest.fixture
def standin(lab):
    """A started stand-in at a world's first start (the lab's unless given), facing +x;
    closed after the test."""
    made = []

    def make(world=None, **kwargs) -> Nav2StandIn:
        world = world or lab
        x, y = world.starts[0]
        s = Nav2StandIn(world, kwargs.pop("port", None) or free_port(), (x, y, 0.0), **kwargs)
        made.append(s)
        return s.start()

    yield make
    for s in made:
        s.close()
