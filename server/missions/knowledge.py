"""What a mission knows, rebuilt from its stored scans: the team grid and its reward surface.

The server keeps one grid for a live team (every patch reaches every robot), and that grid
is the stored panoramas' scans applied in order, so rebuilding from the database shows live
and stored missions alike, on either grid (4 angle layers or 1 occupancy layer) whatever
the mission planned on. Entries advance by the panoramas added since, and the reward
surface recomputes only the poses those panoramas can change (RewardSurface.invalidate).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from server.explore.geometry import GridGeometry
from server.explore.grid import AngleGrid
from server.explore.planners import PlannerOptions
from server.explore.planning import candidate_cells, traversable_mask
from server.explore.registry import grid_layers
from server.explore.reward import RewardSurface
from server.missions.parameters import planner_options
from server.missions.replay import StoredPanorama, replay, stored_panoramas
from server.storage import crud

REWARD_CHUNK_POSES = 512
"""Poses per reward kernel call: the kernel holds the GIL, so the event loop waits at most
one chunk (about 0.1 s on two cores), not the whole surface."""


@dataclass(frozen=True)
class RewardMap:
    """CSQMI reward (nats) at the candidate cells of a mission's grid after `panoramas`."""

    mission_id: int
    grid: str
    panoramas: int
    geometry: GridGeometry
    states: np.ndarray  # int8 (rows, cols) collapsed
    cells: np.ndarray  # int64 (n, 2) (row, col) candidates
    rewards: np.ndarray  # float64 (n,)
    stride: int


class _Entry:
    """One mission's grid of one kind, advanced panorama by panorama, and its rewards."""

    def __init__(self, geometry: GridGeometry, layers: int, options: PlannerOptions):
        self.lock = threading.Lock()
        self.grid = AngleGrid(geometry, layers)
        self.options = options
        self.applied: list[int] = []
        self.surface: RewardSurface | None = None
        self.reward_map: RewardMap | None = None

    def advance(self, panoramas: list[StoredPanorama]) -> None:
        new = panoramas[len(self.applied) :]
        for p, changed in zip(new, replay(self.grid, new), strict=True):
            if self.surface is not None:
                self.surface.invalidate(changed)
            self.applied.append(p.id)


class MissionKnowledge:
    """Grids and reward maps of recently viewed missions (an LRU of `max_entries`; with its
    per-beam cache a reward surface of office holds about 40 MB)."""

    def __init__(self, service, max_entries: int = 4):
        self.service = service
        self.max_entries = max_entries
        self._entries: OrderedDict[tuple[int, int], _Entry] = OrderedDict()
        self._lock = threading.Lock()

    def _load(self, mission_id: int):
        with self.service.sessions() as session:
            mission = crud.get_mission(session, mission_id=mission_id)
            if mission is None:
                raise LookupError(f"no mission {mission_id}")
            panoramas = stored_panoramas(session, mission_id)
            geometry = self.service.catalog.info(mission.world).geometry
            return geometry, planner_options(mission.parameters, mission.planner), panoramas

    def _entry(self, mission_id: int, layers: int, geometry, options) -> _Entry:
        key = (mission_id, layers)
        with self._lock:
            entry = self._entries.get(key)
            if entry is None or entry.grid.geometry != geometry:
                entry = self._entries[key] = _Entry(geometry, layers, options)
            self._entries.move_to_end(key)
            while len(self._entries) > self.max_entries:
                self._entries.popitem(last=False)
            return entry

    def grid(self, mission_id: int, layers: int = 4) -> tuple[AngleGrid, list[StoredPanorama]]:
        """A copy of the mission's grid with `layers` layers, and the panoramas it holds."""
        geometry, options, panoramas = self._load(mission_id)
        entry = self._entry(mission_id, layers, geometry, options)
        with entry.lock:
            entry.advance(panoramas)
            return entry.grid.copy(), panoramas

    def reward_map(self, mission_id: int, grid: str = "angle") -> RewardMap | None:
        """The reward surface over candidate cells; None while the mission has no map.

        Blocking (seconds for a large map the first time): call it from a worker thread.
        Raises LookupError for an unknown mission.
        """
        geometry, options, panoramas = self._load(mission_id)
        if not panoramas:
            return None
        entry = self._entry(mission_id, grid_layers(grid), geometry, options)
        with entry.lock:
            entry.advance(panoramas)
            cached = entry.reward_map
            if cached is not None and cached.panoramas == len(entry.applied):
                return cached
            if entry.surface is None:
                entry.surface = RewardSurface.for_grid(geometry, options.beams, options.model)
            states = entry.grid.collapsed()
            radius_cells = round(options.robot_radius_m / geometry.resolution_m, 6)
            cells = candidate_cells(
                traversable_mask(states, radius_cells), options.candidate_stride
            )
            prob = entry.grid.probabilities()
            rewards = np.empty(len(cells))
            for start in range(0, len(cells), REWARD_CHUNK_POSES):
                chunk = cells[start : start + REWARD_CHUNK_POSES]
                rewards[start : start + len(chunk)] = entry.surface.evaluate(prob, chunk)
            entry.reward_map = RewardMap(
                mission_id,
                grid,
                len(entry.applied),
                geometry,
                states,
                cells,
                rewards,
                options.candidate_stride,
            )
            return entry.reward_map
