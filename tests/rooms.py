"""The two-room world of the planner and ground tests, and a panorama taken in it."""

from __future__ import annotations

import math

import numpy as np

from server.explore.geometry import GridGeometry
from server.explore.grid import AngleGrid
from server.robots.lidar import ground_truth_scan

RES = 0.05
# A 6 x 3 m room split by a wall with a door on the right; the robot starts on the left.
#   ##############
#   #.....#......#
#   #.....#......#
#   #.....   ....#
#   ##############
ROOM = GridGeometry(0.0, 0.0, RES, 60, 120)
ANGLES = 2 * math.pi * np.arange(360) / 360


def room_solid() -> np.ndarray:
    solid = np.zeros(ROOM.shape, dtype=bool)
    solid[:2, :] = solid[-2:, :] = True
    solid[:, :2] = solid[:, -2:] = True
    solid[:, 60:62] = True
    solid[8:24, 60:62] = False  # the door, 0.8 m wide
    return solid


def observe(grid: AngleGrid, solid: np.ndarray, xy, angles: np.ndarray = ANGLES) -> np.ndarray:
    """Insert the exact scan from xy; returns the changed cells (AngleGrid.apply)."""
    ranges = ground_truth_scan(solid, ROOM, *xy, angles, 4.5)
    return grid.apply(grid.panorama_update(*xy, 0.0, angles, ranges, 4.5))
