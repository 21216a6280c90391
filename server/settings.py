"""Typed server settings: VANTAGE_* environment variables, overridden by `vantage serve` flags."""

from __future__ import annotations

import ipaddress
from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

LOOPBACK_NAMES = {"localhost", "ip6-localhost"}
SUPPORTED_DATABASES = ("sqlite", "postgresql")


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and localhost; anything else is reachable from outside."""
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Everything the mission server reads at start. Sizes in bytes, times in seconds."""

    model_config = SettingsConfigDict(env_prefix="VANTAGE_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    viser_port: int = Field(8080, ge=0, le=65535)
    """The viser scene's port on the same host; taken -> the next free one (GET /api/viewer
    reports the bound port); 0 -> any free port."""
    data_dir: Path = Path("./data")
    database_url: str | None = None
    """SQLAlchemy URL of the database: None is the embedded SQLite file in data_dir;
    `postgresql+psycopg://user:password@host:port/name` uses a PostgreSQL server (same
    models and migrations; panorama images stay in data_dir/blobs either way)."""
    api_key: str | None = None
    """With a key set every /api route but /api/health needs `Authorization: Bearer <key>`."""

    max_map_upload_bytes: int = 32 * 1024 * 1024
    """Largest accepted map image + YAML upload."""
    max_map_cells: int = 25_000_000
    """Largest accepted map grid (rows x cols); a larger declared image size is refused
    before it is decoded."""
    world_cache_bytes: int = Field(512 * 1024 * 1024, ge=0)
    """Memory for uploaded worlds kept loaded (least recently used ones are dropped, and
    rebuilt from their stored map when needed); built-in worlds always stay loaded."""
    max_ws_message_bytes: int = 64 * 1024 * 1024
    """Largest robot WebSocket message (a panorama upload at W = 8229 is about 60 MB)."""
    max_event_streams: int = 64
    heartbeat_seconds: float = 10.0
    """Robots send a heartbeat this often; a robot silent for 3 periods is marked lost."""
    sim_time_scale: float = 0.0
    """Simulated robots drive for (path length / speed) * scale real seconds; 0 = instant."""
    sim_speed_mps: float = 0.5
    sim_robot_processes: bool = True
    """Run built-in-world sim robots as niced `vantage robot --sim` processes instead of
    tasks in the server process, so their rendering does not take the API's CPU (the
    latency figures in docs/server.md). Sim robots on uploaded maps always run in process."""
    default_panorama_width: int = 1024
    shutdown_timeout_seconds: float = 10.0
    enable_viser: bool = True
    """Serve the viser scene of the missions (docs/viewer.md) next to the API."""

    @model_validator(mode="after")
    def _default_or_supported_database(self) -> Settings:
        if self.database_url is None:
            self.database_url = f"sqlite:///{self.database_path}"
            return self
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError

        try:
            url = make_url(self.database_url)
        except ArgumentError:
            raise ValueError(
                "VANTAGE_DATABASE_URL is not a database URL (not repeated here: it may hold "
                "a password); e.g. postgresql+psycopg://user:password@host:5432/vantage"
            ) from None
        if url.get_backend_name() not in SUPPORTED_DATABASES:
            raise ValueError(
                f"VANTAGE_DATABASE_URL names a {url.get_backend_name()} database; Vantage "
                f"runs on {' or '.join(SUPPORTED_DATABASES)}"
            )
        return self

    @model_validator(mode="after")
    def _refuse_open_host_without_key(self) -> Settings:
        if not is_loopback(self.host) and not self.api_key:
            raise ValueError(
                f"refusing to listen on non-loopback host {self.host!r} without an API key: "
                "set VANTAGE_API_KEY (clients then send 'Authorization: Bearer <key>')"
            )
        return self

    @property
    def database_path(self) -> Path:
        return self.data_dir / "vantage.sqlite3"

    @property
    def blob_dir(self) -> Path:
        return self.data_dir / "blobs"
