"""The studio's FastAPI app: factory, lifespan (viser, sessions, loops), static page."""

from __future__ import annotations

import asyncio
import logging
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

import web
from server import ws
from server.logs import BundleError
from server.plots import PlotWorker
from server.realtime import Hub
from server.routes import catalog, sessions
from server.security import AccessMiddleware, BodyLimitMiddleware, BodyTooLarge
from server.sessions import NotFound, SessionBusy, SessionError
from server.settings import Settings, get_settings
from server.store import SessionStore

log = logging.getLogger("jaql.app")
WEB_DIR = Path(web.__file__).parent
GIL_SWITCH = 0.001  # [s]


def create_app(settings: Settings | None = None) -> FastAPI:
    """A studio app for these settings (the environment's when None)."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # A control step waits for the GIL while a plot or a backup computes in another
        # thread; a 1 ms switch interval (default 5 ms) keeps that wait short.
        sys.setswitchinterval(GIL_SWITCH)
        viewer = _start_viewer(settings)
        store = SessionStore(settings.data_dir, settings.save_every)
        for problem in store.load_all():
            log.warning("not restored: %s", problem)
        hub = Hub(viewer)
        hub.bind(asyncio.get_running_loop())
        plot_worker = _start_plot_worker(settings)
        app.state.store, app.state.hub, app.state.viewer = store, hub, viewer
        app.state.plot_worker = plot_worker
        syncing = asyncio.create_task(_sync_logs(store))
        try:
            yield
        finally:
            syncing.cancel()
            for session in store.sessions.values():
                session.running = False
            await hub.stop_all()
            store.close()
            if viewer is not None:
                viewer.stop()
            if plot_worker is not None:
                plot_worker.stop()

    app = FastAPI(
        title="JAQL Studio",
        version="0.1.0",
        lifespan=lifespan,
        description="Teach a robot by demonstration and reinforcement (Smart 2002).",
    )
    app.state.settings = settings
    app.add_middleware(
        BodyLimitMiddleware, limit=settings.max_body_bytes, upload_limit=settings.max_upload_bytes
    )
    app.add_middleware(AccessMiddleware, token=settings.token)
    app.include_router(catalog.router)
    app.include_router(sessions.router)
    app.include_router(ws.router)
    if settings.viewer:
        from server.viewer_proxy import router as viewer_router

        app.include_router(viewer_router)
    _add_error_handlers(app)
    _add_page(app)
    return app


async def _sync_logs(store: SessionStore) -> None:
    """Every second, fsync each log with lines not yet on disk (issue 6: at most the last
    second of steps is lost, even when writing pauses)."""
    while True:
        await asyncio.sleep(1.0)
        for session in list(store.sessions.values()):
            try:
                await asyncio.to_thread(session.log.sync_if_due)
            except (OSError, ValueError) as error:  # a closed or vanished log: say so, go on
                log.warning("session %s: log not synced: %s", session.id, error)


def _start_plot_worker(settings: Settings) -> PlotWorker | None:
    if not settings.plot_worker:
        return None
    worker = PlotWorker()
    worker.start()
    return worker


def _start_viewer(settings: Settings):
    if not settings.viewer:
        return None
    from server.viewer import Viewer

    viewer = Viewer(host="127.0.0.1", port=0)
    viewer.start()
    return viewer


def _add_error_handlers(app: FastAPI) -> None:
    def answer(status: int):
        async def handler(request: Request, error: Exception) -> JSONResponse:
            detail = str(error.args[0]) if error.args else str(error)
            return JSONResponse({"detail": detail}, status_code=status)

        return handler

    app.add_exception_handler(SessionBusy, answer(409))
    app.add_exception_handler(BundleError, answer(422))
    app.add_exception_handler(SessionError, answer(422))
    app.add_exception_handler(ValueError, answer(422))  # a world refusing a place, say
    app.add_exception_handler(NotFound, answer(404))
    app.add_exception_handler(BodyTooLarge, answer(413))


def _add_page(app: FastAPI) -> None:
    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(WEB_DIR / "index.html")
