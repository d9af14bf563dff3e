"""FastAPI application factory: routers, error handlers, health, static web UI."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy import text

import server.models  # noqa: F401  (every domain's tables on Base.metadata)
from roadlab_core import __version__
from server.audit import router as audit_router
from server.auth import router as auth_router
from server.auth.deps import CSRF_HEADER, AuthDep, public
from server.auth.guard import RequestGuard
from server.body_limit import BodySizeLimit
from server.campaigns import router as campaigns_router
from server.campaigns import scheduler
from server.config import get_settings
from server.db import SessionDep, SlotDep, size_thread_pool
from server.errors import install_error_handlers
from server.fatigue import router as fatigue_router
from server.fits import router as fits_router
from server.fits import service as fits_service
from server.iterations import router as iterations_router
from server.iterations import service as iterations_service
from server.jobs import router as jobs_router
from server.jobs.runner import hold_runner, stop_runner
from server.recordings import router as recordings_router
from server.references import router as references_router
from server.reports import router as reports_router
from server.rigs import router as rigs_router
from server.runs import router as runs_router
from server.runs.reaper import background_reaper
from server.workers import router as workers_router
from server.workers import service as workers_service

# Every domain's router, mounted under /api in this order.
ROUTERS = (
    auth_router.router,
    audit_router.router,
    recordings_router.router,
    fits_router.router,
    references_router.router,
    rigs_router.router,
    runs_router.router,
    campaigns_router.router,
    reports_router.router,
    workers_router.router,
    fatigue_router.router,
    iterations_router.router,
    jobs_router.router,
)

health_router = APIRouter(tags=["health"])


@health_router.get("/health")
@public
def health(session: SessionDep) -> dict[str, str | int | None]:
    """Server status; ``live_view_port``: where the UI links the worker's live view (null: not configured)."""
    session.execute(text("SELECT 1"))
    return {
        "status": "ok",
        "version": __version__,
        "database": session.get_bind().dialect.name,
        "live_view_port": get_settings().live_view_port,
    }


@asynccontextmanager
async def _lifespan(_app: FastAPI) -> AsyncIterator[None]:
    size_thread_pool()
    jobs_url = hold_runner()  # jobs queued before a restart are run (again)
    try:
        async with background_reaper():  # interrupts runs whose lease expired
            yield
    finally:
        await asyncio.to_thread(stop_runner, jobs_url)


def _install_docs(app: FastAPI) -> None:
    """Swagger UI at /docs and ReDoc at /redoc with the assets vendored under web/vendor/.

    The URLs are relative to the page, so the docs also work behind a path prefix."""

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="openapi.json",
            title=f"{app.title} API",
            swagger_js_url="vendor/swagger-ui/swagger-ui-bundle.js",
            swagger_css_url="vendor/swagger-ui/swagger-ui.css",
            swagger_favicon_url="vendor/swagger-ui/favicon-32x32.png",
        )

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url="openapi.json",
            title=f"{app.title} API",
            redoc_js_url="vendor/redoc/redoc.standalone.js",
            redoc_favicon_url="vendor/swagger-ui/favicon-32x32.png",
            with_google_fonts=False,
        )


def install_domain_hooks() -> None:
    """Lower domains hear from higher ones through hooks, so no import runs back up:
    runs tell campaigns of a terminal run; recordings tell fits of a corrected unit; rigs get
    their utilisation from workers (and runs); runs tell drive iterations of a finished run."""
    scheduler.install()
    iterations_service.install()
    fits_service.install()
    workers_service.install()


def create_app() -> FastAPI:
    app = FastAPI(
        lifespan=_lifespan,
        dependencies=[SlotDep, AuthDep],  # AuthDep: deny by default; routers add roles
        title="RoadLab",
        version=__version__,
        description="Road recordings to rig-safe references, runs, campaigns and reports. All quantities SI.",
        docs_url=None,  # served below from web/vendor (no CDN: labs are often offline)
        redoc_url=None,
    )
    install_domain_hooks()
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit)
    app.add_middleware(RequestGuard)  # Host, Origin, early 401: before any body is read
    settings = get_settings()
    if settings.cors_origins:  # closed unless configured
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "PATCH", "PUT", "DELETE"],
            allow_headers=["Authorization", "Content-Type", CSRF_HEADER],
            allow_credentials=False,  # other origins use tokens, never the browser's sign-in
        )
    app.include_router(health_router, prefix="/api")
    for router in ROUTERS:
        app.include_router(router, prefix="/api")
    _install_docs(app)
    web_dist = Path(__file__).resolve().parent.parent / "web"
    if (web_dist / "index.html").exists():
        app.mount("/", StaticFiles(directory=web_dist, html=True), name="web")
    return app
