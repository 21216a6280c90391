"""What the server and browser benchmarks share: the test extra's packages, free ports, a
`vantage serve` in a subprocess, and Debian's chromium (the in-process server is
server/api/inprocess.py).

httpx and playwright come with the test extra, not with Vantage, so they are imported
only when a benchmark runs (`optional`), with a one-line message when they are missing.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import time
from pathlib import Path

from server.api.inprocess import free_port

TEST_EXTRA = "pip install -e '.[test]'"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
"""Debian's chromium, headless in a container: no sandbox, GPU, updates or first-run UI."""


def optional(module: str):
    """Import a test-extra module (httpx, playwright.sync_api) or exit with how to get it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        raise SystemExit(
            f"this benchmark needs {top}: install the test extra ({TEST_EXTRA})"
        ) from None


def launch_chromium(playwright, extra_args: tuple[str, ...] = ()):
    """Debian's chromium through Playwright, with CHROMIUM_ARGS and any extra flags."""
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"this benchmark needs {CHROMIUM} (apt-get install chromium)")
    return playwright.chromium.launch(executable_path=CHROMIUM, args=[*CHROMIUM_ARGS, *extra_args])


def wait_healthy(url: str, timeout_s: float, alive=lambda: True) -> bool:
    """Poll GET {url}/api/health until it answers 200, the timeout passes or alive() fails."""
    httpx = optional("httpx")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and alive():
        try:
            if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                return True
        except httpx.HTTPError:
            time.sleep(0.1)
    return False


class ServeProcess:
    """`vantage serve` on a free port (or `port`, to restart one on its address) in a
    subprocess, logging to DATA_DIR/server.log."""

    def __init__(self, data_dir: Path, env: dict[str, str] | None = None, port: int = 0):
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.ws_url = f"ws://127.0.0.1:{self.port}"
        cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(self.port)]
        cmd += ["--data-dir", str(data_dir)]
        self.log = open(data_dir / "server.log", "ab")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            cmd, env={**os.environ, **(env or {})}, stdout=self.log, stderr=subprocess.STDOUT
        )

    def start(self, timeout_s: float = 60.0) -> ServeProcess:
        if not wait_healthy(self.url, timeout_s, alive=lambda: self.proc.poll() is None):
            self.stop()
            raise SystemExit(f"the server did not come up (see {self.log.name})")
        return self

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
