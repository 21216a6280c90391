"""Request and response bodies (one family per resource).

Response models forbid fields they do not declare, so a route that returns more than its
model says fails its own response validation: the OpenAPI schema is what the API sends.
Every field's docstring is its description there (`use_attribute_docstrings`).
"""

from __future__ import annotations

from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from server.explore.registry import PlannerSpec, live_planner_spec
from server.missions.states import MissionStatus
from server.missions.worlds_catalog import WorldInfo
from server.storage.models import Decision, Panorama
from server.worlds.model import World

NAME_PATTERN = r"^[A-Za-z0-9_.-]{1,64}$"
LABEL_PATTERN = r"^[^\x00-\x1f\x7f]+$"
"""Text for people: no control characters (PostgreSQL cannot store NUL in text)."""
XY = tuple[float, float]
"""(x, y) in metres, map frame (REP-103: x forward, y left)."""
ID_MAX = 2**63 - 1
"""SQLite's largest integer: no id is above it, and a larger one overflows the driver."""
SEED_MAX = 2**31 - 1
"""Seeds are stored as SQLite integers and fed to numpy's generators."""
COORDINATE_MAX_M = 1e6
"""Bound of a requested map-frame coordinate, metres: far beyond any map, still exact."""
Coordinate = Annotated[float, Field(ge=-COORDINATE_MAX_M, le=COORDINATE_MAX_M, allow_inf_nan=False)]
"""A finite map-frame coordinate in a request, metres (NaN and infinities are refused)."""


class Body(BaseModel):
    """Base of every body: no undeclared fields, field docstrings as descriptions."""

    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True)


# -- requests --


class RobotCreate(Body):
    name: str = Field(pattern=NAME_PATTERN)
    """Unique within the mission: 1-64 letters, digits, '_', '-' or '.'."""
    start: tuple[Coordinate, Coordinate] | None = None
    """Metres, map frame, finite; default: the world's next default start."""
    kind: Literal["sim", "remote"] = "sim"
    """`sim`: the server simulates it; `remote`: a robot connects with its token."""


class MissionCreate(Body):
    name: str = Field(min_length=1, max_length=200, pattern=LABEL_PATTERN)
    """A label for people, without control characters."""
    world: str = Field(pattern=NAME_PATTERN)
    """A world's `name` from GET /api/worlds (1-64 letters, digits, '_', '-' or '.')."""
    planner: str
    """A live planner's `name` from GET /api/planners."""
    robots: list[RobotCreate] = Field(min_length=1, max_length=32)
    """The team, in index order."""
    panorama_width: int | None = Field(None, ge=64, le=8229)
    """Panorama width W in pixels (height follows, SPEC 3); default: the server's."""
    max_panoramas: int | None = Field(None, ge=1, le=100_000)
    """Panorama budget of the whole team; none: until the planners stop."""
    seed: int = Field(0, ge=0, le=SEED_MAX)
    """Seed of the simulated robots' randomness, 0 .. 2^31 - 1."""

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


# -- errors (server/api/errors.py writes them) --


class ErrorMessage(Body):
    detail: str
    """What went wrong, in words."""


class ValidationIssue(Body):
    loc: list[str | int]
    """Where: e.g. ["body", "robots", 0, "name"] or ["path", "mission_id"]."""
    msg: str
    """What is wrong there."""
    type: str
    """pydantic's error type, e.g. `missing`, `int_parsing`."""


class ValidationErrorMessage(ErrorMessage):
    errors: list[ValidationIssue] | None = None
    """For a malformed request: the first 20 problems (absent for a bad map or start)."""


# -- health, viewer, planners --


class Health(Body):
    status: Literal["ok"]
    """Always `ok` when the server answers."""
    version: str
    """Vantage's version."""
    protocol: int
    """The robot protocol version the server speaks (docs/protocol.md)."""
    live_missions: int
    """Missions that have a live runner (running, or robots connected)."""


class ViewerInfo(Body):
    enabled: bool
    """Whether the viser 3D view runs (VANTAGE_ENABLE_VISER)."""
    port: int | None
    """Its port on the server's host (http://<host>:<port>/), none when disabled."""


class PlannerPublic(Body):
    name: str
    """The planner's CLI and API name (MissionCreate.planner)."""
    label: str
    """Its name in reports and tables."""
    summary: str
    """What it does, in a sentence."""
    layers: int
    """Angle layers of the grid it plans on: 4 (angle grid) or 1 (occupancy grid)."""
    live: bool
    """Whether the server can run it in a mission; else only `vantage explore` can."""
    not_live_reason: str | None
    """Why it cannot run live; none when it can."""
    options: list[str]
    """The PlannerOptions fields it reads (docs/results.md)."""

    @classmethod
    def from_spec(cls, spec: PlannerSpec) -> Self:
        return cls(
            name=spec.name,
            label=spec.label,
            summary=spec.summary,
            layers=spec.layers,
            live=spec.live,
            not_live_reason=spec.not_live_reason or None,
            options=list(spec.option_names),
        )


# -- worlds --


class WorldBase(Body):
    name: str
    """The world's name, for MissionCreate.world."""
    kind: str
    """`builtin` (shipped) or `uploaded` (POST /api/maps)."""
    rows: int
    """Grid rows (cells along y)."""
    cols: int
    """Grid columns (cells along x)."""
    resolution_m: float
    """Cell side, metres."""
    origin: XY
    """Map-frame metres of the grid's lower-left corner (ROS map origin)."""
    starts: list[XY]
    """Default robot starts, metres, map frame; robots without a start take them in order."""
    free_area_m2: float
    """Ground-truth free floor area, square metres (2 decimals)."""

    @classmethod
    def from_world(cls, name: str, world: World | WorldInfo, **identity) -> Self:
        """The world's public geometry; `identity` adds the id of an uploaded map."""
        g = world.geometry
        return cls(
            name=name,
            rows=g.rows,
            cols=g.cols,
            resolution_m=g.resolution_m,
            origin=(g.origin_x_m, g.origin_y_m),
            starts=list(world.starts),
            free_area_m2=round(world.free_area_m2, 2),
            **identity,
        )


class BuiltinWorldPublic(WorldBase):
    kind: Literal["builtin"] = "builtin"
    """A world that ships with Vantage."""


class UploadedWorldPublic(WorldBase):
    id: int
    """The uploaded map's id."""
    kind: Literal["uploaded"] = "uploaded"
    """A ROS map uploaded with POST /api/maps."""


WorldPublic = Annotated[BuiltinWorldPublic | UploadedWorldPublic, Field(discriminator="kind")]


# -- missions and robots --


class Pose(Body):
    x: float
    """Metres, map frame."""
    y: float
    """Metres, map frame."""
    yaw: float
    """Heading, radians, counter-clockwise from +x."""


class RobotPublic(Body):
    id: int
    """The robot's database id."""
    name: str
    """Its name, unique within the mission."""
    index: int
    """Its index in the team (0-based; `robot` in captures.json)."""
    kind: Literal["sim", "remote"]
    """`sim`: simulated by the server; `remote`: connects with its token."""
    state: str
    """offline, idle, driving, done (its planner stopped), lost (connection dropped) or
    stopped (the mission is over)."""
    pose: Pose
    """Its last reported pose."""
    goal: XY | None
    """The capture pose it drives to, metres, map frame; none without one."""
    panoramas: int
    """Panoramas it has captured."""
    travelled_m: float
    """Path length driven, metres."""
    start: XY
    """Where it started, metres, map frame."""


class RobotCreated(RobotPublic):
    token: str
    """Its secret for WS /api/robots/connect, shown only here (the server keeps a hash)."""


class MissionPublic(Body):
    id: int
    """The mission's id."""
    name: str
    """Its label."""
    world: str
    """The world's name (GET /api/worlds)."""
    planner: str
    """The planner's name (GET /api/planners)."""
    status: MissionStatus
    """Its state (server/missions/states.py)."""
    termination: str | None
    """Why it ended (e.g. `panorama budget reached`, `operator stop`); none while it runs."""
    status_reason: str | None
    """Why it has its status, when the change had a reason: `server restarted` for a
    mission the server paused (or stopped) at start because it was running when the server
    went down, the termination for a finished one; none after an operator's action."""
    panorama_width: int
    """Panorama width W, pixels."""
    max_panoramas: int | None
    """The team's panorama budget; none: until the planners stop."""
    seed: int
    """Seed of the simulated robots' randomness."""
    panorama_count: int
    """Panoramas stored so far, all robots."""
    bytes_shared: int
    """Bytes of map patches and goals the robots shared, in total."""
    area_covered_m2: float | None
    """Free area of the team map, square metres; none before the first panorama."""
    robots: list[RobotPublic]
    """The team, in index order."""
    created_at: str
    """ISO 8601 time, UTC."""
    started_at: str | None
    """ISO 8601 time of the first start, UTC; none before."""
    finished_at: str | None
    """ISO 8601 time it ended, UTC; none before."""


class MissionCreated(MissionPublic):
    robots: list[RobotCreated]
    """The team, in index order, each with its token."""


class ActionResult(Body):
    id: int
    """The mission's id."""
    status: MissionStatus
    """Its state after the action (`stop` may answer `stopping`, then `stopped`)."""


class ArchiveSize(Body):
    bytes: int
    """Size of GET /api/missions/{id}/archive, bytes."""
    exact: bool
    """True once the mission is over (counted); an estimate while it can still change."""


# -- panoramas and decisions --


class PanoramaPublic(Body):
    id: int
    """The panorama's id."""
    robot: str
    """Name of the robot that captured it."""
    index: int
    """Its index among that robot's panoramas (0-based)."""
    x: float
    """Capture position, metres, map frame."""
    y: float
    """Capture position, metres, map frame."""
    yaw: float
    """Heading at capture, radians (the panorama's centre column, SPEC 3)."""
    time: float
    """Seconds since the mission started."""
    width: int
    """W, pixels."""
    height: int
    """H, pixels."""
    color_url: str
    """Path of its colour PNG (8-bit RGB)."""
    depth_url: str
    """Path of its depth PNG (16-bit range, millimetres, 0 = no return)."""

    @classmethod
    def from_row(cls, p: Panorama, robot: str) -> Self:
        stored = {name: getattr(p, name) for name in ("id", "index", "x", "y", "yaw")}
        return cls(
            **stored,
            robot=robot,
            time=p.t,
            width=p.width,
            height=p.height,
            color_url=f"/api/panoramas/{p.id}/color.png",
            depth_url=f"/api/panoramas/{p.id}/depth.png",
        )


class CandidatePublic(Body):
    x: float
    """Candidate pose, metres, map frame."""
    y: float
    """Candidate pose, metres, map frame."""
    reward: float
    """Its information reward (CSQMI, nats; frontier planners: the frontier's size)."""
    cost: float
    """Its cost from the robot, in the decision's `cost_unit` (metres or seconds)."""
    ratio: float
    """reward / cost, the quantity maximised (SPEC 1.3)."""
    excluded: bool
    """Whether a teammate's goal or a capture nearby excluded it."""


class DecisionPublic(Body):
    """A decision record (SPEC 1.3); fields with a default are absent from older records
    (the route sends only the fields a record has)."""

    id: int
    """The decision's id."""
    planner: str
    """The planner that decided."""
    robot: str
    """Name of the robot it planned for."""
    robot_index: int
    """That robot's index in the team."""
    robot_xy: XY
    """Where the robot was, metres, map frame."""
    goal: XY | None
    """The chosen capture pose, metres; none when the planner stopped."""
    path: list[XY]
    """Path from the robot to the goal, metres, map frame; empty when stopping."""
    reward: float
    """The goal's reward (as CandidatePublic.reward); 0 when stopping."""
    cost: float
    """The goal's cost in `cost_unit` (path metres, or seconds of mission time); 0 when
    stopping."""
    cost_unit: str = "m"
    """`m` (path length) or `s` (mission time: driving and capturing)."""
    ratio: float
    """reward / cost."""
    phase: str | None = None
    """`explore` (the goal is near an open frontier) or `refine` (new views of known walls)."""
    threshold: float | None = None
    """The reward the goal had to reach, nats."""
    candidates: list[CandidatePublic]
    """The top candidates, best first."""
    candidate_count: int
    """Candidates scored."""
    excluded_count: int
    """Candidates excluded by teammates' goals or captures."""
    termination: str | None
    """Why the planner stopped; none when it chose a goal."""
    stop_detail: str | None = None
    """The stop's numbers, e.g. "best candidate 31.2 nats < refine threshold 35 nats"."""
    lift: int | None = None
    """Refining by pixels: the known wall segments under 20 px the goal's view would image at
    20 px or more (the goal has the most per cost among the best refining candidates)."""
    retry: bool = False
    """Whether the planner would have stopped with the robot's failed goals kept from it (no
    other candidate left, or none worth a panorama), so they were tried again (until one
    has failed twice)."""
    order_detail: str | None = None
    """With explore_order: why another exploring view went before the best by reward / cost,
    e.g. "first of 3 exploring views in the shortest drive through them; the best by reward
    / cost, at (4.2, 1.0) m, is view 2"."""
    choice_detail: str | None = None
    """Why the goal is not the listed candidate with the best reward / cost: frontier takes
    the nearest group by path, and the default explores first, so refining views that rank
    higher wait while frontiers remain (their count and the best of them are named)."""
    ground_detail: str | None = None
    """Why the robot planned at half its clearance: shut in where it stands by the map, in a
    pocket too small for another panorama, or cut off from the team's panorama places."""
    seconds: dict[str, float]
    """Wall time of the decision's steps (e.g. ground, reward, total), seconds."""
    time: str
    """ISO 8601 time it was stored, UTC."""

    @classmethod
    def from_row(cls, d: Decision, robot: str) -> Self:
        return cls.model_validate(
            {
                **d.record,
                "id": d.id,
                "robot": robot,
                "robot_index": d.record.get("robot"),
                "time": d.created_at.isoformat(),
            }
        )


# -- binary bodies --


def binary_response(
    media_type: str, description: str, headers: dict[str, str] | None = None
) -> dict[int | str, dict]:
    """OpenAPI `responses=` of a route whose 200 body is a file, not JSON; `headers` are the
    response headers it sets, with their descriptions."""
    schema = {"type": "string", "format": "binary"}
    response = {"description": description, "content": {media_type: {"schema": schema}}}
    if headers:
        response["headers"] = {
            name: {"description": text, "schema": {"type": "string"}}
            for name, text in headers.items()
        }
    return {200: response}
