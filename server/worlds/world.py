"""Worlds by what a user names: a built-in world or a map_server YAML file.

The world API in one import: World (model.py), make_world and world_from_map
(build.py), check_starts (starts.py) and load_world. The modules below this one
import neither it nor builtin.py, so there is no import cycle.
"""

from __future__ import annotations

from pathlib import Path

from server.worlds.build import make_world, world_from_map
from server.worlds.builtin import BUILTIN_WORLDS, builtin_world
from server.worlds.errors import WorldError
from server.worlds.model import World
from server.worlds.rosmap import load_map
from server.worlds.starts import check_starts

__all__ = [
    "World",
    "WorldError",
    "check_starts",
    "load_world",
    "make_world",
    "world_from_map",
]


def load_world(name_or_yaml_path: str | Path) -> World:
    """A built-in world by name (drawn or a shipped map), or a world from a map_server YAML.

    Raises WorldError (MapError for a bad map file) with the reason.
    """
    text = str(name_or_yaml_path)
    if text in BUILTIN_WORLDS:
        return builtin_world(text)
    path = Path(text)
    if path.suffix.lower() in (".yaml", ".yml") or path.exists():
        return world_from_map(load_map(path))
    names = ", ".join(BUILTIN_WORLDS)
    raise WorldError(
        f"unknown world '{text}': not a built-in world ({names}) nor a map_server .yaml file"
    )
