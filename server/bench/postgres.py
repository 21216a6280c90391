"""A throwaway PostgreSQL server for the tests and the load benchmark: Debian's `postgresql`
binaries, initdb in a temporary folder, a free local port, run as a non-root user.

PostgreSQL refuses to run as root, and CI runs as root: then the cluster belongs to the
`postgres` account the Debian package creates and every command runs through `runuser`.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

SERVICE_USER = "postgres"
START_TIMEOUT_S = 60


class PostgresUnavailableError(RuntimeError):
    """No PostgreSQL binaries, or the server did not start (the reason is the message)."""


def bin_dir() -> Path:
    """The folder of initdb and pg_ctl: $PATH first, then Debian's /usr/lib/postgresql/N/bin
    (not on $PATH there), newest version first."""
    found = shutil.which("initdb")
    if found:
        return Path(found).parent
    for folder in sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=_version, reverse=True):
        if (Path(folder) / "initdb").is_file():
            return Path(folder)
    raise PostgresUnavailableError(
        "no PostgreSQL binaries (initdb): install Debian's postgresql package "
        "(apt-get install postgresql)"
    )


def _version(folder: str) -> int:
    try:
        return int(Path(folder).parent.name)
    except ValueError:
        return 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LocalPostgres:
    """initdb + pg_ctl start on 127.0.0.1:<free port>, trust authentication for local
    connections only; stop() shuts it down and deletes its folder. Use as a context manager.

    fsync and synchronous_commit keep their defaults: the durability tests kill the Vantage
    server, not PostgreSQL, but a commit here is as durable as on a production server.
    """

    def __init__(self, root: Path | None = None):
        self._own_root = root is None
        self.root = Path(root or tempfile.mkdtemp(prefix="vantage-pg-"))
        self.data = self.root / "data"
        self.port = _free_port()
        self.user = None if os.geteuid() != 0 else SERVICE_USER
        self.bin = bin_dir()
        self._databases = 0

    def _run(self, *cmd: str, timeout: float = START_TIMEOUT_S) -> str:
        argv = [str(self.bin / cmd[0]), *cmd[1:]]
        if self.user is not None:
            argv = ["runuser", "-u", self.user, "--", *argv]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
        if done.returncode != 0:
            raise PostgresUnavailableError(
                f"{cmd[0]} failed ({done.returncode}): {(done.stderr or done.stdout).strip()}"
            )
        return done.stdout

    def start(self) -> LocalPostgres:
        if self.user is not None:
            try:
                account = pwd.getpwnam(self.user)
            except KeyError:
                raise PostgresUnavailableError(
                    f"running as root and there is no '{self.user}' account to run "
                    "PostgreSQL as (Debian's postgresql package creates it)"
                ) from None
            os.chown(self.root, account.pw_uid, account.pw_gid)
        self._run("initdb", "-D", str(self.data), "-U", "postgres", "--auth=trust", "-E", "UTF8")
        return self.start_again()

    def halt(self) -> None:
        """Shut the server down and keep its data, as an outage would; start_again() brings
        it back on the same port."""
        self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")

    def start_again(self) -> LocalPostgres:
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1"
        log = self.root / "postgres.log"
        self._run("pg_ctl", "-D", str(self.data), "-l", str(log), "-o", options, "-w", "start")
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1):
                    return self
            except OSError:
                time.sleep(0.1)
        raise PostgresUnavailableError(f"PostgreSQL did not listen on port {self.port}")

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{database}"

    def new_database(self, prefix: str = "vantage") -> str:
        """A fresh empty database; its SQLAlchemy URL."""
        import psycopg

        self._databases += 1
        name = f"{prefix}_{self._databases}"
        with psycopg.connect(
            f"host=127.0.0.1 port={self.port} user=postgres dbname=postgres", autocommit=True
        ) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def stop(self) -> None:
        if self.data.exists():
            # Never started, or already gone: the folder still goes.
            with contextlib.suppress(PostgresUnavailableError, subprocess.TimeoutExpired):
                self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
        if self._own_root:
            shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> LocalPostgres:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
