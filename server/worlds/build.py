"""Making worlds: from a solid mask or any ROS map, filling in paint, posters and starts."""

from __future__ import annotations

import numpy as np

from server.explore.geometry import GridGeometry
from server.worlds.errors import WorldError
from server.worlds.model import DEFAULT_WALL_HEIGHT_M, World
from server.worlds.posters import Poster, place_posters
from server.worlds.rosmap import OccupancyMap
from server.worlds.starts import check_starts, default_starts

# Wall paints for worlds without their own colours, one per 4 m block of the map.
WALL_PALETTE = np.array(
    [
        (214, 206, 190),
        (190, 204, 214),
        (206, 214, 190),
        (222, 196, 180),
        (200, 190, 214),
        (184, 196, 188),
        (226, 218, 170),
        (196, 176, 160),
    ],
    dtype=np.uint8,
)
PALETTE_BLOCK_M = 4.0


def palette_colors(geometry: GridGeometry, seed: int = 0) -> np.ndarray:
    """uint8 (rows, cols, 3): a paint per PALETTE_BLOCK_M square, so walls differ by area."""
    x, y = geometry.world_from_cell(np.arange(geometry.rows)[:, None], np.arange(geometry.cols))
    bx = np.floor(x / PALETTE_BLOCK_M).astype(np.int64)
    by = np.floor(y / PALETTE_BLOCK_M).astype(np.int64)
    h = (bx * 73856093) ^ (by * 19349663) ^ (seed * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    return WALL_PALETTE[(h >> 16) % len(WALL_PALETTE)]


def make_world(
    name: str,
    geometry: GridGeometry,
    solid: np.ndarray,
    starts=None,
    *,
    base_color: np.ndarray | None = None,
    posters: tuple[Poster, ...] | None = None,
    poster_seed: int = 0,
    wall_height_m: float = DEFAULT_WALL_HEIGHT_M,
    description: str = "",
) -> World:
    """A world from its solid mask, filling in what is not given.

    base_color defaults to palette_colors; posters to place_posters (long straight
    wall runs, seeded by poster_seed); starts to default_starts. Given starts are
    not checked here: check_starts says why a start is unusable.
    """
    solid = np.asarray(solid, dtype=bool)
    if solid.shape != geometry.shape:
        raise WorldError(f"world '{name}': solid is {solid.shape}, geometry {geometry.shape}")
    if base_color is None:
        base_color = palette_colors(geometry)
    if posters is None:
        posters = place_posters(solid, geometry, seed=poster_seed)
    if starts is None:
        starts = default_starts(solid, geometry)
    return World(
        name,
        geometry,
        solid,
        tuple(starts),
        base_color,
        posters,
        wall_height_m=wall_height_m,
        description=description,
    )


def world_from_map(occupancy_map: OccupancyMap, starts=None) -> World:
    """Any ROS map as a world: its occupied and unknown cells are solid, at its resolution.

    Without starts, the YAML's own `starts` key gives them (checked: a bad one is a
    WorldError naming the map), else default_starts picks them in the largest
    traversable region.
    """
    from_yaml = starts is None and bool(occupancy_map.metadata.starts)
    world = make_world(
        occupancy_map.name,
        occupancy_map.geometry,
        occupancy_map.obstacles,
        occupancy_map.metadata.starts if from_yaml else starts,
        description=f"ROS map '{occupancy_map.name}'",
    )
    if from_yaml:
        try:
            check_starts(world, world.starts)
        except WorldError as exc:
            raise WorldError(f"{occupancy_map.name}.yaml: 'starts': {exc}") from exc
    return world
