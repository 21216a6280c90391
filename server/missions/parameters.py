"""A mission's planner options as stored in its parameters (and its archive's manifest)."""

from __future__ import annotations

import math
from dataclasses import fields, replace

from server.explore.planners import PlannerOptions
from server.explore.registry import planner_spec

STORED_OPTIONS = tuple(
    f.name
    for f in fields(PlannerOptions)
    if f.type in ("int", "float", "str", "bool", "float | None", "int | None")
)
"""The scalar options (None for an optional threshold that is off), which a mission keeps;
the beam model keeps its defaults."""


PREDATED = {"opaque_walls": False}
"""What a stored document that does not name an option ran with, where that differs from
the option's default today: opaque_walls became the default on 2026-12-24, and a mission
stored before it existed also stored the refine bars (90 / 75 nats) set for the plain
layers. Read for stored missions (planner_options) and for benchmark run folders
(evaluation.runs.RunSpec.made_it); an option added at a default that keeps the old
behaviour needs no entry."""


def options_document(options: PlannerOptions) -> dict:
    """{"robot_radius_m": ..., "min_reward": ..., "refine_reward": ...}: every scalar option,
    thresholds included, so a mission's parameters say how its planner was set."""
    return {name: getattr(options, name) for name in STORED_OPTIONS}


def planner_options(parameters: dict | None, planner: str) -> PlannerOptions:
    """The options a mission was created with; the planner's defaults for any it does not
    name (missions stored before an option existed)."""
    stored = (parameters or {}).get("planner_options", {})
    known = {k: v for k, v in stored.items() if k in STORED_OPTIONS}
    if stored:
        known = {**PREDATED, **known}
    return replace(planner_spec(planner).options(), **known)


_OPTION_TYPES = {f.name: f.type for f in fields(PlannerOptions) if f.name in STORED_OPTIONS}


def parse_option(text: str) -> tuple[str, object]:
    """("refine_reward", 75.0) from "refine_reward=75": one scalar planner option, typed as
    PlannerOptions declares it ("none" for an optional threshold that is off). ValueError
    naming the problem."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise ValueError(f"a planner option is NAME=VALUE, got {text!r}")
    kind = _OPTION_TYPES.get(name)
    if kind is None:
        raise ValueError(f"no planner option {name!r}; options: {', '.join(STORED_OPTIONS)}")
    if kind.endswith(" | None") and value.lower() == "none":
        return name, None
    if kind == "bool":
        if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
            raise ValueError(f"{name} is true or false, got {value!r}")
        return name, value.lower() in ("true", "1", "yes")
    convert = {"int": int, "float": float, "str": str}[kind.removesuffix(" | None")]
    try:
        converted = convert(value)
    except ValueError:
        raise ValueError(f"{name} takes a number, got {value!r}") from None
    if isinstance(converted, float) and not math.isfinite(converted):
        raise ValueError(f"{name} takes a finite number, got {value!r}")
    return name, converted
