"""Alembic environment: migrations written against server.storage.models' metadata."""

import os
from pathlib import Path

from alembic import context
from sqlalchemy import create_engine

from server.storage.models import Base

target_metadata = Base.metadata


def database_url() -> str:
    """The server passes its URL; `alembic upgrade head` from a shell reads alembic.ini's
    SQLite default, unless VANTAGE_DATABASE_URL names the database as for the server."""
    if context.config.config_file_name and os.environ.get("VANTAGE_DATABASE_URL"):
        return os.environ["VANTAGE_DATABASE_URL"]
    return context.config.get_main_option("sqlalchemy.url")


def run_migrations_offline() -> None:
    context.configure(
        url=database_url(),
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    url = database_url()
    if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url)
    with engine.connect() as connection:
        context.configure(
            connection=connection, target_metadata=target_metadata, render_as_batch=True
        )
        with context.begin_transaction():
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
