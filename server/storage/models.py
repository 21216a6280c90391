"""The database schema: one table per entity; Alembic migrations are written from it."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    JSON,
    BigInteger,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

BigInt = BigInteger().with_variant(Integer(), "sqlite")
"""64-bit ids and counters: the API accepts ids up to 2**63 - 1 and a mission can share more
than 2 GB. SQLite's INTEGER already is 64-bit, and its INTEGER PRIMARY KEY must stay the
rowid (a BIGINT key would not number itself), so only PostgreSQL gets BIGINT."""


def utc_now() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    pass


class UploadedMap(Base):
    """A ROS map a user uploaded; it becomes a world named `name`."""

    __tablename__ = "uploaded_maps"

    id: Mapped[int] = mapped_column(BigInt, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    yaml_text: Mapped[str] = mapped_column(Text)
    """The map_server YAML as uploaded."""
    image_sha256: Mapped[str] = mapped_column(String(64))
    """The map image (PGM or PNG) in the blob store."""
    rows: Mapped[int] = mapped_column(Integer)
    cols: Mapped[int] = mapped_column(Integer)
    resolution_m: Mapped[float] = mapped_column(Float)
    """Metres per cell."""
    info: Mapped[str | None] = mapped_column(Text, nullable=True)
    """What GET /api/worlds shows of the world, as JSON (worlds_catalog.WorldInfo), so a
    restarted server lists it without rebuilding it; null until then for older uploads."""
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)


class Mission(Base):
    """One exploration mission and its parameters; status follows missions.states."""

    __tablename__ = "missions"

    id: Mapped[int] = mapped_column(BigInt, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    world: Mapped[str] = mapped_column(String(100))
    planner: Mapped[str] = mapped_column(String(40))
    status: Mapped[str] = mapped_column(String(20), default="created")
    termination: Mapped[str | None] = mapped_column(Text, nullable=True)
    panorama_width: Mapped[int] = mapped_column(Integer)
    max_panoramas: Mapped[int | None] = mapped_column(Integer, nullable=True)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    parameters: Mapped[dict] = mapped_column(JSON, default=dict)
    bytes_shared: Mapped[int] = mapped_column(BigInt, default=0)
    messages_shared: Mapped[int] = mapped_column(BigInt, default=0)
    area_covered_m2: Mapped[float | None] = mapped_column(Float, nullable=True)
    """Free area of the team map, updated with every panorama."""
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)

    robots: Mapped[list[Robot]] = relationship(
        back_populates="mission", order_by="Robot.index", cascade="all, delete-orphan"
    )


class Robot(Base):
    """A mission's robot: simulated (run by the server) or remote, with a hashed token."""

    __tablename__ = "robots"
    __table_args__ = (UniqueConstraint("mission_id", "name"),)

    id: Mapped[int] = mapped_column(BigInt, primary_key=True)
    mission_id: Mapped[int] = mapped_column(BigInt, ForeignKey("missions.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(100))
    kind: Mapped[str] = mapped_column(String(10))
    token_sha256: Mapped[str] = mapped_column(String(64), index=True)
    start_x: Mapped[float] = mapped_column(Float)
    start_y: Mapped[float] = mapped_column(Float)
    state: Mapped[str] = mapped_column(String(20), default="offline")
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    yaw: Mapped[float] = mapped_column(Float, default=0.0)
    travelled_m: Mapped[float] = mapped_column(Float, default=0.0)

    mission: Mapped[Mission] = relationship(back_populates="robots")


class Panorama(Base):
    """One acknowledged capture: pose, sizes, the planning scan and its images' digests."""

    __tablename__ = "panoramas"
    __table_args__ = (
        UniqueConstraint("robot_id", "index"),
        Index("ix_panoramas_mission_id_id", "mission_id", "id"),
    )

    id: Mapped[int] = mapped_column(BigInt, primary_key=True)
    mission_id: Mapped[int] = mapped_column(BigInt, ForeignKey("missions.id", ondelete="CASCADE"))
    robot_id: Mapped[int] = mapped_column(BigInt, ForeignKey("robots.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    yaw: Mapped[float] = mapped_column(Float)
    t: Mapped[float] = mapped_column(Float)
    """Seconds since the mission started."""
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    meta: Mapped[dict] = mapped_column(JSON, default=dict)
    """The <index>.json fields (SPEC 3): fov, camera height, depth scale and kind."""
    color_sha256: Mapped[str] = mapped_column(String(64))
    depth_sha256: Mapped[str] = mapped_column(String(64))
    color_bytes: Mapped[int] = mapped_column(Integer)
    depth_bytes: Mapped[int] = mapped_column(Integer)
    """Sizes of the two PNGs, for archive sizes without reading the blobs."""
    scan: Mapped[bytes] = mapped_column(LargeBinary)
    """float32 (2, K) little-endian: beam angles (map frame, rad) and ranges (m, NaN = none)."""
    z_max_m: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)


class Decision(Base):
    """A planner's decision record (SPEC 1.3) for one robot, in order."""

    __tablename__ = "decisions"
    __table_args__ = (Index("ix_decisions_mission_id_id", "mission_id", "id"),)

    id: Mapped[int] = mapped_column(BigInt, primary_key=True)
    mission_id: Mapped[int] = mapped_column(BigInt, ForeignKey("missions.id", ondelete="CASCADE"))
    robot_id: Mapped[int] = mapped_column(BigInt, ForeignKey("robots.id", ondelete="CASCADE"))
    goal_x: Mapped[float | None] = mapped_column(Float, nullable=True)
    goal_y: Mapped[float | None] = mapped_column(Float, nullable=True)
    termination: Mapped[str | None] = mapped_column(Text, nullable=True)
    record: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)


class Event(Base):
    """The operator-visible history of a mission (status changes, panoramas, decisions)."""

    __tablename__ = "events"
    __table_args__ = (
        Index("ix_events_mission_id_id", "mission_id", "id"),
        Index("ix_events_kind_mission_id_id", "kind", "mission_id", "id"),
    )

    id: Mapped[int] = mapped_column(BigInt, primary_key=True)
    mission_id: Mapped[int] = mapped_column(BigInt, ForeignKey("missions.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(40))
    data: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
