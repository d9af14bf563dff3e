"""FastAPI application factory: routers, error handlers, health, static web UI."""

from __future__ import annotations

import importlib
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.staticfiles import StaticFiles
from sqlalchemy import text

from server import __version__
from server.body_limit import BodySizeLimit
from server.db import SessionDep
from server.errors import install_error_handlers

# Domain routers, mounted if present (each package exposes `router`).
DOMAINS = ("recordings", "fits", "references", "rigs", "runs", "campaigns", "reports", "workers")

health_router = APIRouter(tags=["health"])


@health_router.get("/health")
def health(session: SessionDep) -> dict[str, str]:
    session.execute(text("SELECT 1"))
    return {"status": "ok", "version": __version__, "database": session.get_bind().dialect.name}


@asynccontextmanager
async def _lifespan(_app: FastAPI) -> AsyncIterator[None]:
    from server.runs.reaper import background_reaper  # interrupts runs whose lease expired

    async with background_reaper():
        yield


def create_app() -> FastAPI:
    app = FastAPI(
        lifespan=_lifespan,
        title="RoadLab",
        version=__version__,
        description="Road recordings to rig-safe references, runs, campaigns and reports. All quantities SI.",
    )
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit)
    app.include_router(health_router, prefix="/api")
    for name in DOMAINS:
        try:
            module = importlib.import_module(f"server.{name}.router")
        except ModuleNotFoundError as exc:
            if exc.name in (f"server.{name}", f"server.{name}.router"):
                continue
            raise
        app.include_router(module.router, prefix="/api")
    web_dist = Path(__file__).resolve().parent.parent / "web"
    if (web_dist / "index.html").exists():
        app.mount("/", StaticFiles(directory=web_dist, html=True), name="web")
    return app
