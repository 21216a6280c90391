"""Worlds a mission can use: the built-ins (drawn and shipped maps) and uploaded ROS maps,
loaded once and cached."""

from __future__ import annotations

import threading

from sqlalchemy.orm import Session, sessionmaker

from server.storage import crud
from server.storage.blobs import BlobStore
from server.worlds.build import world_from_map
from server.worlds.builtin import BUILTIN_WORLDS, builtin_world
from server.worlds.errors import WorldError
from server.worlds.model import World
from server.worlds.rosmap import map_from_bytes


class WorldCatalog:
    def __init__(self, sessions: sessionmaker[Session], blobs: BlobStore):
        self._sessions = sessions
        self._blobs = blobs
        self._cache: dict[str, World] = {}
        self._lock = threading.Lock()

    def names(self) -> list[str]:
        """The built-in worlds' names, drawn worlds first (see BUILTIN_WORLDS)."""
        return list(BUILTIN_WORLDS)

    def get(self, name: str) -> World:
        """The world called `name`; raises WorldError naming the choices when there is none."""
        with self._lock:
            if name in self._cache:
                return self._cache[name]
        if name in BUILTIN_WORLDS:
            world = builtin_world(name)
        else:
            with self._sessions() as session:
                row = crud.get_uploaded_map(session, name=name)
                if row is None:
                    uploaded = [m.name for m in crud.list_uploaded_maps(session)]
                    choices = ", ".join([*BUILTIN_WORLDS, *uploaded])
                    raise WorldError(f"unknown world '{name}'; choose one of {choices}")
                yaml_text, digest = row.yaml_text, row.image_sha256
            world = world_from_map(map_from_bytes(name, yaml_text, self._blobs.get(digest)))
        with self._lock:
            self._cache[name] = world
        return world
