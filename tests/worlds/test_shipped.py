"""The shipped maps: files and notice in the package, names that load anywhere, lazily."""

from __future__ import annotations

import fnmatch
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from server.worlds.builtin import BUILTIN_WORLDS, builtin_world
from server.worlds.errors import WorldError
from server.worlds.shipped import MAPS_DIR, SHIPPED_MAPS, map_path
from server.worlds.world import load_world

REPO = Path(__file__).resolve().parents[2]
LICENCES = {"small_house": "MIT-0", "willow": "BSD", "depot": "Apache-2.0", "lse_arena": "BSD"}


def test_the_maps_folder_holds_every_pair_and_a_notice():
    assert MAPS_DIR == REPO / "server" / "worlds" / "maps"
    for name in SHIPPED_MAPS:
        assert map_path(name).is_file()
        assert map_path(name).with_suffix(".pgm").is_file()
    notice = (MAPS_DIR / "NOTICE.md").read_text()
    for name, licence in LICENCES.items():
        row = next(line for line in notice.splitlines() if line.startswith(f"| `{name}` |"))
        assert row.endswith(f"| {licence} |"), row
    assert "Version 2.0, January 2004" in (MAPS_DIR / "LICENSE-Apache-2.0.txt").read_text()


def test_package_data_ships_every_file_of_the_maps_folder():
    """Every file in maps/ matches a package-data pattern, so a wheel carries it."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    patterns = config["package-data"]["server.worlds"]
    files = sorted(p.relative_to(MAPS_DIR.parent).as_posix() for p in MAPS_DIR.iterdir())
    assert len(files) == 2 * len(SHIPPED_MAPS) + 2
    for file in files:
        assert any(fnmatch.fnmatch(file, pattern) for pattern in patterns), file


@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_a_shipped_map_loads_by_name_as_from_its_yaml(name):
    world = load_world(name)
    assert world is builtin_world(name)  # drawn once per process, like the drawn worlds
    from_yaml = load_world(map_path(name))
    assert world.name == from_yaml.name == name
    assert world.geometry == from_yaml.geometry
    assert (world.solid == from_yaml.solid).all()
    # A robot process loads the world by name: it must get the server's starts.
    assert world.starts == from_yaml.starts


def test_builtin_names_list_the_drawn_worlds_first():
    assert list(BUILTIN_WORLDS) == ["hallway", "lab", "office", *SHIPPED_MAPS]
    with pytest.raises(WorldError, match="unknown shipped map 'moon'"):
        map_path("moon")


def test_importing_the_worlds_reads_no_map():
    """Naming the worlds is free: a map is read the first time it is asked for."""
    code = (
        "import server.worlds.world, server.cli\n"
        "from server.worlds.builtin import builtin_world\n"
        "print(builtin_world.cache_info().currsize)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "0"
