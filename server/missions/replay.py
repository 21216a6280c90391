"""A mission's stored panoramas, and its team grid rebuilt from their scans.

The server keeps one grid for a live team (every patch reaches every robot), and that grid
is the stored panoramas' scans applied in capture order. The live mission after a restart,
the archive's map and the console's and viewer's grids are all this one replay.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from sqlalchemy.orm import Session

from server.explore.grid import AngleGrid
from server.storage import crud


@dataclass(frozen=True)
class StoredPanorama:
    """A panorama row's small part, detached from its session."""

    id: int
    robot_id: int
    index: int
    x: float
    y: float
    yaw: float
    t: float
    width: int
    height: int
    z_max_m: float
    angles: np.ndarray
    ranges: np.ndarray
    meta: dict
    color_sha256: str
    depth_sha256: str

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


def stored_panoramas(session: Session, mission_id: int) -> list[StoredPanorama]:
    """Every panorama of the mission, in capture order, with its decoded scan."""
    out = []
    for row in crud.list_panoramas(session, mission_id=mission_id):
        angles, ranges = crud.scan_arrays(row)
        out.append(
            StoredPanorama(
                row.id,
                row.robot_id,
                row.index,
                row.x,
                row.y,
                row.yaw,
                row.t,
                row.width,
                row.height,
                row.z_max_m,
                angles,
                ranges,
                dict(row.meta or {}),
                row.color_sha256,
                row.depth_sha256,
            )
        )
    return out


def replay(grid: AngleGrid, panoramas: Iterable[StoredPanorama]) -> Iterator[np.ndarray]:
    """Apply each panorama's scan to grid in order, yielding the cells each one changed."""
    for p in panoramas:
        update = grid.panorama_update(p.x, p.y, p.yaw, p.angles, p.ranges, p.z_max_m)
        yield grid.apply(update)


def replayed_grid(geometry, layers: int, panoramas: Iterable[StoredPanorama]) -> AngleGrid:
    """A new grid of `layers` layers holding these panoramas."""
    grid = AngleGrid(geometry, layers)
    for _ in replay(grid, panoramas):
        pass
    return grid
