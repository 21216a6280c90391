"""What the `vantage` commands share: the user-error type, X,Y points, world and map
arguments, and printing a result."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from server.worlds.shipped import MAPS_DIR, SHIPPED_MAPS


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def parse_point(text: str) -> tuple[float, float]:
    """An `X,Y` argument in metres."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    return x, y


def whole_number(minimum: int):
    """An argparse type: a whole number >= minimum (argparse names the option it is for)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    parse.__name__ = f"whole number >= {minimum}"
    return parse


def finite_number(minimum: float, *, above: bool = False, what: str = "number"):
    """An argparse type: a finite number >= minimum (> minimum when `above`)."""
    relation = ">" if above else ">="

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {what}, got {text!r}") from None
        if not (math.isfinite(value) and (value > minimum if above else value >= minimum)):
            raise argparse.ArgumentTypeError(
                f"must be a finite {what} {relation} {minimum:g}, got {text}"
            )
        return value

    parse.__name__ = f"{what} {relation} {minimum:g}"
    return parse


def port_number(text: str) -> int:
    """An argparse type: a TCP port, 0-65535 (0: one the system picks)."""
    value = whole_number(0)(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"a TCP port is 0-65535, got {value}")
    return value


MIN_PANORAMA_WIDTH = 8
MAX_PANORAMA_WIDTH = 8229
"""Stitched panorama widths the commands take: the API's bounds (8229 is the paper's)."""


def panorama_width(text: str) -> int:
    """An argparse type: a stitched panorama width in pixels."""
    value = whole_number(MIN_PANORAMA_WIDTH)(text)
    if value > MAX_PANORAMA_WIDTH:
        raise argparse.ArgumentTypeError(
            f"at most {MAX_PANORAMA_WIDTH} px (the paper's width), got {value}"
        )
    return value


positive_metres = finite_number(0, above=True, what="distance")
"""An argparse type: a finite distance > 0 in metres."""


def resolve_map(text: str):
    """A ROS map for a `--map` argument: a YAML path or a shipped map's name."""
    from server.worlds.rosmap import MapError, load_map

    path = Path(text)
    if not path.suffix and not path.exists():
        path = MAPS_DIR / f"{text}.yaml"
    try:
        return load_map(path)
    except MapError as exc:
        raise CliError(str(exc)) from exc


def world_source(text: str) -> str:
    """What load_world takes for a world argument: a built-in name (a drawn world or a
    shipped map), or a map YAML path given with or without its .yaml."""
    path = Path(text)
    if text not in SHIPPED_MAPS and path.suffix not in (".yaml", ".yml") and not path.exists():
        candidate = path.with_name(f"{path.name}.yaml")
        if candidate.exists():
            return str(candidate)
    return text


def resolve_world(text: str):
    """The world a `--world` argument names; CliError when there is none."""
    from server.worlds.errors import WorldError
    from server.worlds.world import load_world

    text = world_source(text)
    try:
        return load_world(text)
    except WorldError as exc:
        raise CliError(str(exc)) from exc


def log(message: str) -> None:
    """Progress and notes go to stderr, so stdout holds only results."""
    print(message, file=sys.stderr)


def emit(result: dict, as_json: bool) -> None:
    """A result as one JSON line, or as `key: value` lines."""
    if as_json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
