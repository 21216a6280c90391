"""Browser tests: a real `vantage serve` (tests/api/live_server.py) and Debian's chromium."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from browser import DESKTOP, house_map_files, launch_chromium
from live_server import ServerProcess, free_port
from playwright.sync_api import expect

# Sim robots drive at a fifth of real time: a goal takes about a second, so the operator
# (the test) can pause a running mission before its budget is spent.
SERVER_ENV = {"VANTAGE_SIM_TIME_SCALE": "0.2", "VANTAGE_ENABLE_VISER": "1"}
# The machine is shared (three test workers on two cores, the page's WebGL in software):
# give the page time to react before an expectation fails. Only a failing wait pays it.
expect.set_options(timeout=30_000)


@pytest.fixture(scope="module")
def browser():
    """Per module: Playwright's sync API keeps an event loop running in this thread while
    it is open, which would break asyncio.run() in whatever tests run after it."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = launch_chromium(playwright)
        yield browser
        browser.close()


@pytest.fixture(scope="session")
def server(tmp_path_factory) -> ServerProcess:
    """One server for the browser tests (start-up takes seconds), viser on a free port."""
    env = {**SERVER_ENV, "VANTAGE_VISER_PORT": str(free_port())}
    server = ServerProcess(tmp_path_factory.mktemp("web-server"), env).start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def client(server):
    with httpx.Client(base_url=server.url, timeout=60) as c:
        yield c


@pytest.fixture
def page(browser, server):
    """A fresh desktop-sized page; uncaught page errors are collected in page.errors."""
    context = browser.new_context(viewport=DESKTOP, accept_downloads=True)
    page = context.new_page()
    page.errors = []
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    page.set_default_timeout(45_000)
    yield page
    context.close()


@pytest.fixture(scope="session")
def house_map() -> tuple[Path, Path]:
    return house_map_files()
