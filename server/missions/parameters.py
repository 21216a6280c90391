"""A mission's planner options as stored in its parameters (and its archive's manifest)."""

from __future__ import annotations

from dataclasses import fields, replace

from server.explore.planners import PlannerOptions
from server.explore.registry import planner_spec

STORED_OPTIONS = tuple(
    f.name
    for f in fields(PlannerOptions)
    if f.type in ("int", "float", "str", "bool", "float | None")
)
"""The scalar options (None for an optional threshold that is off), which a mission keeps;
the beam model keeps its defaults."""


def options_document(options: PlannerOptions) -> dict:
    """{"robot_radius_m": ..., "min_reward": ..., "refine_reward": ...}: every scalar option,
    thresholds included, so a mission's parameters say how its planner was set."""
    return {name: getattr(options, name) for name in STORED_OPTIONS}


def planner_options(parameters: dict | None, planner: str) -> PlannerOptions:
    """The options a mission was created with; the planner's defaults for any it does not
    name (missions stored before an option existed)."""
    stored = (parameters or {}).get("planner_options", {})
    known = {k: v for k, v in stored.items() if k in STORED_OPTIONS}
    return replace(planner_spec(planner).options(), **known)
