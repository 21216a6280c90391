"""Request and response bodies (one family per resource)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from server.explore.registry import live_planner_spec

NAME_PATTERN = r"^[A-Za-z0-9_.-]{1,64}$"


class RobotCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=NAME_PATTERN)
    start: tuple[float, float] | None = None
    """Metres, map frame; default: the world's next default start."""
    kind: Literal["sim", "remote"] = "sim"


class MissionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    world: str = Field(min_length=1, max_length=100)
    planner: str
    robots: list[RobotCreate] = Field(min_length=1, max_length=32)
    panorama_width: int | None = Field(None, ge=64, le=8229)
    max_panoramas: int | None = Field(None, ge=1, le=100_000)
    seed: int = 0

    @field_validator("planner")
    @classmethod
    def _live_planner(cls, value: str) -> str:
        return live_planner_spec(value).name

    @model_validator(mode="after")
    def _unique_names(self) -> MissionCreate:
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ValueError("robot names must be unique within a mission")
        return self
