"""A world: the ground-truth floor plan a simulated team explores, and its 2.5D appearance.

Every solid cell is a wall block from the floor to wall_height_m (Wolfenstein
style); the floor and ceiling are flat. That is all a level RGB-D camera on a
ground robot needs: depth to walls, floor and ceiling, and colour with fine
detail where it matters, on posters and signs.

Resolution: a world keeps its map's own grid, as loaded (depot's 0.04 m stays
0.04 m). Resampling would move walls by up to half a cell and can close or open
one-cell doorways, and the ground truth is what the map says. Everything
downstream (the robots' grids, the quality metric) takes world.geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from server.explore.geometry import FREE, OCCUPIED, GridGeometry
from server.worlds.errors import WorldError
from server.worlds.posters import Poster, place_posters
from server.worlds.rosmap import OccupancyMap, load_map
from server.worlds.starts import check_starts, default_starts

__all__ = [
    "World",
    "WorldError",
    "check_starts",
    "load_world",
    "make_world",
    "world_from_map",
]

DEFAULT_WALL_HEIGHT_M = 2.5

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


@dataclass(frozen=True, eq=False)
class World:
    """The ground truth of one simulated environment. Arrays are read-only."""

    name: str
    geometry: GridGeometry
    """The grid, in the map frame; the map's own resolution (see the module doc)."""
    solid: np.ndarray
    """bool (rows, cols): walls and obstacles; a ROS map's occupied and unknown cells."""
    starts: tuple[tuple[float, float], ...]
    """Default robot starts (x, y), metres, map frame; robots take them in order."""
    base_color: np.ndarray
    """uint8 (rows, cols, 3): the paint of each solid cell (ignored on free cells)."""
    posters: tuple[Poster, ...] = ()
    wall_height_m: float = DEFAULT_WALL_HEIGHT_M
    floor_rgb: tuple[int, int, int] = (170, 160, 146)
    """Mean floor colour; the renderer lays 0.5 m tiles with grout and speckle."""
    ceiling_rgb: tuple[int, int, int] = (226, 226, 220)
    """Mean ceiling colour; the renderer draws 0.6 m panels, some of them lights."""
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        shape = self.geometry.shape
        solid = np.array(self.solid, dtype=bool)
        color = np.array(self.base_color, dtype=np.uint8)
        if solid.shape != shape:
            raise WorldError(f"world '{self.name}': solid is {solid.shape}, geometry {shape}")
        if color.shape != (*shape, 3):
            raise WorldError(f"world '{self.name}': base_color is {color.shape}, need {shape}+3")
        if not self.wall_height_m > 0:
            raise WorldError(f"world '{self.name}': wall height must be positive")
        for a in (solid, color):
            a.flags.writeable = False
        object.__setattr__(self, "solid", solid)
        object.__setattr__(self, "base_color", color)
        object.__setattr__(self, "starts", tuple((float(x), float(y)) for x, y in self.starts))
        object.__setattr__(self, "posters", tuple(self.posters))

    @property
    def free(self) -> np.ndarray:
        """bool (rows, cols): the cells that are not solid."""
        return ~self.solid

    @property
    def free_area_m2(self) -> float:
        return float(np.count_nonzero(~self.solid)) * self.geometry.resolution_m**2

    def ground_truth_states(self) -> np.ndarray:
        """int8 (rows, cols): FREE / OCCUPIED, as a fully known collapsed grid would be."""
        return np.where(self.solid, OCCUPIED, FREE).astype(np.int8)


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

    Without starts, default_starts picks them in the largest traversable region.
    """
    return make_world(
        occupancy_map.name,
        occupancy_map.geometry,
        occupancy_map.obstacles,
        starts,
        description=f"ROS map '{occupancy_map.name}'",
    )


def load_world(name_or_yaml_path: str | Path) -> World:
    """A built-in world by name, or a world from a map_server YAML file.

    Raises WorldError (MapError for a bad map file) with the reason.
    """
    # builtin draws its worlds with make_world, so it is imported here, not at the top.
    from server.worlds.builtin import BUILTIN_WORLDS, builtin_world

    text = str(name_or_yaml_path)
    if text in BUILTIN_WORLDS:
        return builtin_world(text)
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml") or path.exists():
        return world_from_map(load_map(path))
    names = ", ".join(sorted(BUILTIN_WORLDS))
    raise WorldError(
        f"unknown world '{text}': not a built-in world ({names}) nor a map_server .yaml file"
    )
