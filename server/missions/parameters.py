"""A mission's planner options as stored in its parameters (and its archive's manifest)."""

from __future__ import annotations

from dataclasses import fields, replace

from server.explore.planners import PlannerOptions

STORED_OPTIONS = tuple(f.name for f in fields(PlannerOptions) if f.type in ("int", "float", "str"))
"""The scalar options, which a mission keeps; the beam model keeps its defaults."""


def options_document(options: PlannerOptions) -> dict:
    """{"robot_radius_m": ..., "min_reward": ..., "refine_reward": ...}: every scalar option,
    thresholds included, so a mission's parameters say how its planner was set."""
    return {name: getattr(options, name) for name in STORED_OPTIONS}


def planner_options(parameters: dict | None) -> PlannerOptions:
    """The options a mission was created with; defaults for any it does not name."""
    stored = (parameters or {}).get("planner_options", {})
    known = {k: v for k, v in stored.items() if k in STORED_OPTIONS}
    return replace(PlannerOptions(), **known)
