"""The database engine (SQLite: WAL, synchronous=FULL, busy timeout; or PostgreSQL),
sessions and migrations at start."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS_DIR = Path(__file__).resolve().parent.parent.parent / "migrations"
BUSY_TIMEOUT_MS = 10_000
POSTGRES_POOL_SIZE = 10
"""Connections kept open per server: the API's request threads and the missions' writers
share them; more wait up to the pool timeout rather than failing."""


class DatabaseUnavailableError(RuntimeError):
    """The configured database cannot be reached (its URL is in the message, no password)."""


def _on_sqlite_connect(dbapi_connection, _record) -> None:
    # FULL: a committed panorama or decision survives power loss, not only a process kill.
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA synchronous=FULL")
    cursor.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.close()


def make_engine(url: str) -> Engine:
    """SQLite with the pragmas above, or PostgreSQL, whose defaults (fsync, synchronous
    commit, READ COMMITTED) already make a commit durable once it returns."""
    if make_url(url).get_backend_name() == "postgresql":
        return create_engine(
            url, pool_size=POSTGRES_POOL_SIZE, max_overflow=POSTGRES_POOL_SIZE, pool_pre_ping=True
        )
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 10})
    event.listen(engine, "connect", _on_sqlite_connect)
    return engine


def alembic_config(url: str) -> Config:
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    # ConfigParser interpolation: a URL-encoded password's % must be doubled.
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def migrate(url: str) -> None:
    """Bring the database to the newest schema (`alembic upgrade head`); DatabaseUnavailableError
    when the server cannot be reached."""
    try:
        command.upgrade(alembic_config(url), "head")
    except OperationalError as exc:
        raise unreachable(url, exc) from None


def unreachable(url: str, exc: OperationalError) -> DatabaseUnavailableError:
    """The error for a database the server cannot reach: its URL (password hidden) and the
    driver's first line."""
    shown = make_url(url).render_as_string(hide_password=True)
    return DatabaseUnavailableError(f"cannot reach the database {shown}: {driver_reason(exc)}")


def driver_reason(exc: Exception) -> str:
    """The first line of the database driver's message (SQLAlchemy wraps it in .orig)."""
    return str(getattr(exc, "orig", None) or exc).strip().splitlines()[0]


def check_writable(engine: Engine) -> None:
    """DatabaseUnavailableError when the server can read the database but not write it (a
    read-only file in a writable folder): the migrations had nothing to write, and every
    mission's first write would fail instead. The probe writes a row as it is, and takes
    it back."""
    try:
        with engine.connect() as connection, connection.begin() as transaction:
            connection.execute(text("UPDATE alembic_version SET version_num = version_num"))
            transaction.rollback()
    except OperationalError as exc:
        shown = engine.url.render_as_string(hide_password=True)
        reason = driver_reason(exc)
        raise DatabaseUnavailableError(f"cannot write to the database {shown}: {reason}") from None


def session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)
