"""The real ROS maps that ship inside the package: their folder, names and files.

The maps live in maps/ beside this module (origins and licences in maps/NOTICE.md)
and are package data, so they are there in an editable install, a wheel and any
clone. This module imports nothing heavy: the command line reads it at start-up.
"""

from __future__ import annotations

from pathlib import Path

from server.worlds.errors import WorldError

MAPS_DIR = Path(__file__).resolve().parent / "maps"
"""The folder of the shipped map_server pairs, <name>.yaml + <name>.pgm."""

SHIPPED_MAPS = ("small_house", "willow", "depot", "lse_arena")
"""The shipped maps' names, in the order the console lists them after the drawn worlds."""


def map_path(name: str) -> Path:
    """The map_server YAML of the shipped map `name`."""
    if name not in SHIPPED_MAPS:
        names = ", ".join(SHIPPED_MAPS)
        raise WorldError(f"unknown shipped map '{name}'; the shipped maps are {names}")
    return MAPS_DIR / f"{name}.yaml"
