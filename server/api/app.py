"""The app factory: settings in, a FastAPI app with its database, services and routes out."""

from __future__ import annotations

import logging
import sys
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import Depends, FastAPI
from fastapi.staticfiles import StaticFiles

from server import __version__
from server.api.deps import KeyGate, require_api_key
from server.api.errors import error_responses, install_error_handlers
from server.api.routes import (
    console,
    health,
    missions,
    panoramas,
    planners,
    session,
    sockets,
    viewer,
    viewer_proxy,
    worlds,
)
from server.missions.export import remove_abandoned_builds
from server.missions.service import MissionService
from server.settings import Settings
from server.storage.blobs import BlobStore
from server.storage.db import check_writable, make_engine, migrate, session_factory
from server.viewer.scene import start_viewer

log = logging.getLogger("vantage.api")
WEB_DIR = Path(__file__).resolve().parents[2] / "web"
GIL_SWITCH_INTERVAL_S = 0.001
"""While the server runs, a thread that holds the GIL is asked to hand it over after 1 ms
instead of Python's 5 ms: the event loop and the request threads wait for it after every
socket read and query, while the missions' planners and ORM writes keep it busy."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """A server on settings.data_dir: migrations applied, interrupted missions paused."""
    settings = settings or Settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    migrate(settings.database_url)
    engine = make_engine(settings.database_url)
    check_writable(engine)
    sessions = session_factory(engine)
    read_sessions = session_factory(engine.execution_options(isolation_level="AUTOCOMMIT"))
    blobs = BlobStore(settings.blob_dir)
    blobs.check_writable()
    service = MissionService(settings, sessions, blobs)
    recovered = service.recover()
    if recovered:
        log.warning("%d interrupted mission(s) are paused; resume them to continue", recovered)
    abandoned = remove_abandoned_builds(settings.data_dir)
    if abandoned:
        log.info("removed %d build folder(s) an interrupted archive or export left", abandoned)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        switch_interval_s = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        service.set_address(settings.host, app.state.port or settings.port)
        viewer = start_viewer(settings, service) if settings.enable_viser else None
        app.state.viewer = viewer
        try:
            yield
        finally:
            await service.shutdown()
            if viewer is not None:
                viewer.stop()
            engine.dispose()
            sys.setswitchinterval(switch_interval_s)

    app = FastAPI(title="Vantage", version=__version__, lifespan=lifespan)
    app.state.settings = settings
    app.state.sessions = sessions
    app.state.read_sessions = read_sessions
    app.state.blobs = blobs
    app.state.service = service
    app.state.port = None
    install_error_handlers(app)
    app.add_middleware(KeyGate)
    app.include_router(health.router)
    app.include_router(session.router)
    protected = [Depends(require_api_key)]
    for router in (
        worlds.router,
        planners.router,
        missions.router,
        panoramas.router,
        console.router,
        viewer.router,
    ):
        app.include_router(router, dependencies=protected, responses=error_responses(401))
    app.include_router(sockets.router)  # sockets check the key themselves (close 4401)
    app.include_router(viewer_proxy.router)  # checks the key itself (401, close 4401)
    mount_console(app)
    return app


def mount_console(app: FastAPI) -> None:
    """The browser console (web/) at /, when the checkout has it."""
    if WEB_DIR.is_dir():
        app.mount("/", StaticFiles(directory=WEB_DIR, html=True), name="console")
