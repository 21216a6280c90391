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

import numpy as np

from server.explore.geometry import FREE, OCCUPIED, GridGeometry
from server.worlds.errors import WorldError
from server.worlds.posters import Poster

DEFAULT_WALL_HEIGHT_M = 2.5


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
