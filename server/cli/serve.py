"""`vantage serve` (SPEC 2.5) and `vantage robot`: the mission server and one robot process
speaking the robot protocol to it."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
from pathlib import Path

from server.cli.common import (
    CliError,
    finite_number,
    log,
    panorama_width,
    port_number,
    resolve_world,
    whole_number,
)


class RedactKeys(logging.Filter):
    """Log lines with ?access_token= show *** instead of the API key (uvicorn's access log
    for HTTP, its error log for the WebSocket lines "WebSocket /path?query" [accepted])."""

    KEY = re.compile(r"(access_token=)[^&\s\"]*")

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(
                self.KEY.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args
            )
        return True


M_MMAP_THRESHOLD = -3
"""glibc's mallopt() parameter (malloc.h)."""


def return_large_frees_to_the_os(threshold_bytes: int = 1 << 20) -> None:
    """Keep every allocation over threshold_bytes mmapped, so freeing it returns its memory.

    glibc raises its mmap threshold after a large block is freed; later map-sized arrays
    then come from the heap, and freeing them leaves the memory with the process: the
    server's resident set grew about 50 MB per 4 M-cell map upload and never came back
    (docs/server.md, Memory). A fixed threshold turns that adjustment off.
    """
    import ctypes

    # Not glibc (no mallopt): that allocator has its own policy.
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).mallopt(M_MMAP_THRESHOLD, threshold_bytes)


def _serve(args: argparse.Namespace) -> None:
    import uvicorn
    from pydantic import ValidationError
    from sqlalchemy.exc import SQLAlchemyError

    from server.api.app import create_app
    from server.settings import Settings
    from server.storage.blobs import BlobStoreError
    from server.storage.db import DatabaseUnavailableError

    flags = {k: v for k, v in vars(args).items() if k in ("host", "port", "viser_port", "data_dir")}
    try:
        settings = Settings(**{k: v for k, v in flags.items() if v is not None})
    except ValidationError as exc:
        messages = (e["msg"].removeprefix("Value error, ") for e in exc.errors())
        raise CliError("; ".join(messages)) from None
    _check_data_dir(settings.data_dir)
    lock = _lock_data_dir(settings.data_dir)  # held until the process ends
    database_lock = _lock_database(settings.database_url)  # PostgreSQL: the same, for its rows
    _check_port_free(settings.host, settings.port)
    return_large_frees_to_the_os()
    try:
        app = create_app(settings)
    except (DatabaseUnavailableError, BlobStoreError) as exc:
        raise CliError(str(exc)) from None
    except (OSError, SQLAlchemyError) as exc:
        raise CliError(_database_problem(settings.database_url, exc)) from None
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        ws_max_size=settings.max_ws_message_bytes,
        timeout_graceful_shutdown=int(settings.shutdown_timeout_seconds),
        log_level="info",
    )
    server = uvicorn.Server(config)
    for name in ("uvicorn.access", "uvicorn.error"):  # .error logs each socket's path
        logging.getLogger(name).addFilter(RedactKeys())
    app.state.port = settings.port
    log(f"vantage: http://{settings.host}:{settings.port}, data in {settings.data_dir}")
    server.run()
    if database_lock is not None:
        database_lock.close()
    lock.close()


DATA_DIR_LOCK = ".vantage-serve.lock"
"""In the data folder: the file a running `vantage serve` holds locked (with its pid)."""


def _lock_data_dir(folder: Path):
    """The data folder's lock, taken: a second server on the same folder would mark the
    first's running missions as interrupted and drive its robots too. The operating system
    drops the lock when the process ends, however it ends."""
    import fcntl

    path = folder / DATA_DIR_LOCK
    try:
        handle = open(path, "a+")  # noqa: SIM115 - held open for the server's life
    except OSError as exc:
        raise CliError(f"cannot write into the data folder {folder}: {exc.strerror}") from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip() or "unknown"
        handle.close()
        raise CliError(
            f"the data folder {folder} is in use by another vantage serve (pid {holder}); "
            "stop it, or give this one another --data-dir"
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


DATABASE_LOCK_KEY = 0x76616E74616765
"""PostgreSQL advisory lock a running `vantage serve` holds on its database ("vantage")."""


def _lock_database(url: str):
    """On PostgreSQL, a session advisory lock on the database, held on a connection of its
    own for the server's life, or None on SQLite (its file is in the locked data folder).
    Two servers with their own data folders on one database would each take the other's
    running missions for interrupted ones; PostgreSQL drops the lock with the connection."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import OperationalError, SQLAlchemyError
    from sqlalchemy.pool import NullPool

    from server.storage.db import unreachable

    if make_url(url).get_backend_name() != "postgresql":
        return None
    try:
        connection = create_engine(url, poolclass=NullPool).connect()
        held = connection.execute(
            text("SELECT pg_try_advisory_lock(:key)"), {"key": DATABASE_LOCK_KEY}
        ).scalar()
    except OperationalError as exc:  # as the migrations would say it
        raise CliError(str(unreachable(url, exc))) from None
    except SQLAlchemyError as exc:
        raise CliError(_database_problem(url, exc)) from None
    if not held:
        connection.close()
        shown = make_url(url).render_as_string(hide_password=True)
        raise CliError(
            f"the database {shown} is in use by another vantage serve; stop it, or give "
            "this one a database of its own"
        )
    connection.commit()  # the lock is the session's: it outlives the transaction
    return connection


def _check_data_dir(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise CliError(f"--data-dir {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot make the data folder {folder}: {exc.strerror}") from None


def _check_port_free(host: str, port: int) -> None:
    """One line before the banner when the HTTP port is taken (uvicorn would log it late)."""
    import socket

    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
            probe.bind((host, port))
    except OSError as exc:
        raise CliError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def _database_problem(url: str, exc: Exception) -> str:
    """One line for a database URL the server cannot open, its password hidden."""
    from sqlalchemy.engine import make_url

    try:
        shown = make_url(url).render_as_string(hide_password=True)
    except Exception:
        shown = "(unreadable URL)"
    reason = " ".join(str(getattr(exc, "orig", None) or exc).split())[:300]
    where = " (VANTAGE_DATABASE_URL)" if os.environ.get("VANTAGE_DATABASE_URL") else ""
    return f"cannot open the database {shown}{where}: {reason}"


def _robot(args: argparse.Namespace) -> None:
    import asyncio

    from server.robots.client import (
        DEFAULT_GIVE_UP_AFTER_S,
        ClientError,
        RobotClient,
        SimulatedDriver,
    )

    give_up = DEFAULT_GIVE_UP_AFTER_S if args.give_up_after is None else args.give_up_after
    if not give_up >= 0:
        raise CliError(f"--give-up-after must be 0 (never) or more seconds, not {give_up:g}")

    if args.ros2 and args.sim:
        raise CliError("give --sim or --ros2, not both")
    _check_robot_server(args.server)
    if args.ros2:
        _ros2_robot(args)
        return
    if not args.sim:
        raise CliError("give --sim or --ros2 ZENOH_ENDPOINT; see examples/ for other robots")
    if not args.world:
        raise CliError("--sim needs --world")
    world = resolve_world(args.world)
    driver = SimulatedDriver(world, args.panorama_width, time_scale=args.time_scale, seed=args.seed)
    token = _robot_token(args)
    api_key = args.api_key or os.environ.get("VANTAGE_ROBOT_API_KEY")
    client = RobotClient(args.server, token, driver, api_key=api_key, give_up_after_s=give_up)
    try:
        print(f"stopped: {asyncio.run(client.run())}")
    except ClientError as exc:
        raise CliError(str(exc)) from None


def _ros2_robot(args: argparse.Namespace) -> None:
    """A ROS 2 robot through its Zenoh router or bridge (server/robots/ros2)."""
    import asyncio

    try:
        from server.robots.ros2.adapter import run_adapter
        from server.robots.ros2.config import ConfigError, load_config
    except ImportError as exc:
        raise CliError(
            f"--ros2 needs the ros2 extra (pip install 'vantage[ros2]'): {exc}"
        ) from None
    from server.robots.client import ClientError

    token = _robot_token(args)
    try:
        config = load_config(args.ros2_config)
    except ConfigError as exc:
        raise CliError(str(exc)) from None
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    api_key = args.api_key or os.environ.get("VANTAGE_ROBOT_API_KEY")
    run = run_adapter(args.ros2, args.server, token, config, args.panorama_width, api_key)
    try:
        print(f"stopped: {asyncio.run(run)}", flush=True)
    except ClientError as exc:
        raise CliError(str(exc)) from None


def _check_robot_server(url: str) -> None:
    if not url.startswith(("ws://", "wss://")):
        hint = ""
        if url.startswith(("http://", "https://")):
            hint = f" (the robot endpoint of {url.split('/api')[0]} is {'ws' + url[4:]})"
        raise CliError(f"--server must be a ws:// or wss:// URL, got {url!r}{hint}")


def _robot_token(args: argparse.Namespace) -> str:
    """--token or VANTAGE_ROBOT_TOKEN, checked as the server would read it."""
    from pydantic import ValidationError

    from server.robots import protocol

    token = args.token or os.environ.get("VANTAGE_ROBOT_TOKEN")
    if not token:
        raise CliError("give --token or set VANTAGE_ROBOT_TOKEN")
    try:
        protocol.Hello(protocol=protocol.PROTOCOL_VERSION, token=token)
    except ValidationError as exc:
        problem = exc.errors()[0]["msg"]
        raise CliError(f"--token is not a robot token ({problem.lower()})") from None
    return token


def add_serve(commands) -> None:
    serve = commands.add_parser("serve", help="run the mission server (SPEC 2.5)")
    serve.add_argument("--host", help="bind address (default 127.0.0.1, VANTAGE_HOST)")
    serve.add_argument("--port", type=port_number, help="HTTP port (default 8000, VANTAGE_PORT)")
    serve.add_argument("--viser-port", type=port_number, help="viewer port (default 8080)")
    serve.add_argument("--data-dir", type=Path, help="database and blobs (default ./data)")
    serve.set_defaults(run=_serve)


def add_robot(commands) -> None:
    robot = commands.add_parser("robot", help="run one robot against a server")
    robot.add_argument("--sim", action="store_true", help="a simulated robot")
    robot.add_argument("--server", required=True, help="ws://HOST:PORT/api/robots/connect")
    robot.add_argument("--token", help="the robot's token (or VANTAGE_ROBOT_TOKEN)")
    robot.add_argument(
        "--ros2",
        metavar="ZENOH_ENDPOINT",
        help="a ROS 2 / Nav2 robot through Zenoh, e.g. tcp/192.168.1.20:7447 (docs/real-robots.md)",
    )
    robot.add_argument("--ros2-config", type=Path, help="YAML of topics, frames, camera (--ros2)")
    robot.add_argument("--world", help="the mission's world (simulated robots)")
    robot.add_argument("--panorama-width", type=panorama_width, default=1024)
    robot.add_argument(
        "--time-scale", type=finite_number(0), default=0.0, help="sim driving time factor"
    )
    robot.add_argument(
        "--seed", type=whole_number(0), default=0, help="depth noise seed (simulated robots)"
    )
    robot.add_argument("--api-key", help="the server's API key, if it has one")
    robot.add_argument(
        "--give-up-after",
        type=float,
        metavar="SECONDS",
        help="stop retrying after this long without a connection to the server; 0 = never "
        "(default 300, the client's DEFAULT_GIVE_UP_AFTER_S)",
    )
    robot.set_defaults(run=_robot)
