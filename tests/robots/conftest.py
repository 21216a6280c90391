"""Box rooms for the camera and stitching tests: exact geometry, known distances."""

from __future__ import annotations

import numpy as np
import pytest

from server.explore.geometry import GridGeometry
from server.worlds.world import World, make_world


def box_world(
    half_x_m: float = 2.0, half_y_m: float = 2.0, wall_height_m: float = 2.5, posters=()
) -> World:
    """A free rectangle [-half_x, half_x] x [-half_y, half_y] in 0.1 m walls, at 0.05 m.

    The walls' inner faces lie exactly on x = +-half_x and y = +-half_y.
    """
    res = 0.05
    cols, rows = round(2 * half_x_m / res) + 4, round(2 * half_y_m / res) + 4
    geometry = GridGeometry(-half_x_m - 0.1, -half_y_m - 0.1, res, rows, cols)
    solid = np.ones(geometry.shape, dtype=bool)
    solid[2:-2, 2:-2] = False
    return make_world(
        "box", geometry, solid, [(0.0, 0.0)], posters=posters, wall_height_m=wall_height_m
    )


@pytest.fixture
def box_room():
    """Factory: box_room(half_x_m=2, half_y_m=2, wall_height_m=2.5, posters=())."""
    return box_world
