"""Worlds a mission can use: the built-ins (drawn and shipped maps) and uploaded ROS maps.

Built-in worlds are few and small, and stay loaded. Uploaded worlds can be large (a 25 M-cell
map is about 100 MB of arrays), so they are kept in a least-recently-used cache bounded by
bytes (`VANTAGE_WORLD_CACHE_BYTES`) and rebuilt from their stored map when needed again;
what the world list shows of them (`WorldInfo`) is small, kept for every world, and stored
with each uploaded map, so a restarted server lists them without rebuilding one.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from server.explore.geometry import GridGeometry
from server.storage import crud
from server.storage.blobs import BlobStore
from server.worlds.build import world_from_map
from server.worlds.builtin import BUILTIN_WORLDS, builtin_world
from server.worlds.errors import WorldError
from server.worlds.model import World
from server.worlds.rosmap import map_from_bytes

DEFAULT_CACHE_BYTES = 512 * 1024 * 1024


@dataclass(frozen=True)
class WorldInfo:
    """What GET /api/worlds shows of a world, without its arrays."""

    geometry: GridGeometry
    starts: tuple[tuple[float, float], ...]
    """Default robot starts (x, y), metres, map frame."""
    free_area_m2: float

    @classmethod
    def of(cls, world: World) -> WorldInfo:
        return cls(world.geometry, world.starts, world.free_area_m2)

    def to_json(self) -> str:
        g = self.geometry
        return json.dumps({
            "geometry": [g.origin_x_m, g.origin_y_m, g.resolution_m, g.rows, g.cols],
            "starts": [list(xy) for xy in self.starts],
            "free_area_m2": self.free_area_m2,
        })  # fmt: skip

    @classmethod
    def from_json(cls, text: str) -> WorldInfo:
        data = json.loads(text)
        ox, oy, res, rows, cols = data["geometry"]
        starts = tuple((float(x), float(y)) for x, y in data["starts"])
        geometry = GridGeometry(float(ox), float(oy), float(res), int(rows), int(cols))
        return cls(geometry, starts, float(data["free_area_m2"]))


def world_bytes(world: World) -> int:
    """The memory a world's arrays hold (its grid-sized masks and paint)."""
    return world.solid.nbytes + world.base_color.nbytes


class WorldCatalog:
    def __init__(
        self,
        sessions: sessionmaker[Session],
        blobs: BlobStore,
        cache_bytes: int = DEFAULT_CACHE_BYTES,
    ):
        self._sessions = sessions
        self._blobs = blobs
        self.cache_bytes = cache_bytes
        """Bound of the uploaded worlds kept in memory, bytes (world_bytes)."""
        self._builtin: dict[str, World] = {}
        self._uploaded: OrderedDict[str, World] = OrderedDict()
        self._uploaded_bytes = 0
        self._info: dict[str, WorldInfo] = {}
        self._lock = threading.Lock()
        self._loading: dict[str, threading.Lock] = {}

    def names(self) -> list[str]:
        """The built-in worlds' names, drawn worlds first (see BUILTIN_WORLDS)."""
        return list(BUILTIN_WORLDS)

    def get(self, name: str) -> World:
        """The world called `name`; raises WorldError naming the choices when there is none.

        Blocking: an uploaded world that is not cached is rebuilt from its stored map.
        """
        world = self._cached(name)
        if world is not None:
            return world
        with self._lock:
            loading = self._loading.setdefault(name, threading.Lock())
        try:
            with loading:  # one build per world at a time; the others wait for it
                world = self._cached(name)
                if world is None:
                    world = self._load(name)
                    self.put(name, world)
                    if name not in BUILTIN_WORLDS:
                        self._store_info(name, WorldInfo.of(world))  # for an older upload
        finally:
            with self._lock:
                self._loading.pop(name, None)
        return world

    def info(self, name: str) -> WorldInfo:
        """The world's public geometry and starts. An uploaded world's are stored with its
        map; one uploaded before they were is loaded once, and then they are stored too."""
        with self._lock:
            info = self._info.get(name)
        if info is None and name not in BUILTIN_WORLDS:
            info = self._stored_info(name)
        if info is None:
            info = WorldInfo.of(self.get(name))  # get() stores an uploaded world's info
        with self._lock:
            self._info[name] = info
        return info

    def _stored_info(self, name: str) -> WorldInfo | None:
        with self._sessions() as session:
            row = crud.get_uploaded_map(session, name=name)
            text = row.info if row is not None else None
        return WorldInfo.from_json(text) if text else None

    def _store_info(self, name: str, info: WorldInfo) -> None:
        with self._sessions() as session:
            row = crud.get_uploaded_map(session, name=name)
            if row is not None and row.info is None:
                row.info = info.to_json()
                session.commit()

    def put(self, name: str, world: World) -> None:
        """Cache a world (an uploaded one counts against cache_bytes, and may be evicted)."""
        with self._lock:
            self._info[name] = WorldInfo.of(world)
            if name in BUILTIN_WORLDS:
                self._builtin[name] = world
                return
            old = self._uploaded.pop(name, None)
            if old is not None:
                self._uploaded_bytes -= world_bytes(old)
            self._uploaded[name] = world
            self._uploaded_bytes += world_bytes(world)
            while self._uploaded_bytes > self.cache_bytes and self._uploaded:
                _, evicted = self._uploaded.popitem(last=False)
                self._uploaded_bytes -= world_bytes(evicted)

    def cached(self) -> tuple[list[str], int]:
        """(names of the uploaded worlds in memory, least recently used first; their bytes)."""
        with self._lock:
            return list(self._uploaded), self._uploaded_bytes

    def _cached(self, name: str) -> World | None:
        with self._lock:
            if name in self._builtin:
                return self._builtin[name]
            world = self._uploaded.get(name)
            if world is not None:
                self._uploaded.move_to_end(name)
            return world

    def _load(self, name: str) -> World:
        if name in BUILTIN_WORLDS:
            return builtin_world(name)
        with self._sessions() as session:
            row = crud.get_uploaded_map(session, name=name)
            if row is None:
                uploaded = [m.name for m in crud.list_uploaded_maps(session)]
                choices = ", ".join([*BUILTIN_WORLDS, *uploaded])
                raise WorldError(f"unknown world '{name}'; choose one of {choices}")
            yaml_text, digest = row.yaml_text, row.image_sha256
        return world_from_map(map_from_bytes(name, yaml_text, self._blobs.get(digest)))
