"""The ASGI app: ``uvicorn service.main:app``."""

from __future__ import annotations

import gc
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.metadata import version as package_version
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.middleware.cors import CORSMiddleware

import ston_core
import ston_plan

from .. import DISTRIBUTION
from ..layers import Layers, open_store
from ..settings import Settings, get_settings
from .admission import Admission
from .handlers import install
from .jobs import open_jobs
from .observability import RequestContext, configure_logging
from .processes import Runner
from .routes import _docs, batch, docs, health, layers, ogc, page, processes, routing, solvers
from .security import SecurityHeaders


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    # Everything imported so far lives as long as the process: move it out of
    # the collector's sight, so the full collections that a large request's
    # many small objects trigger do not walk numpy, scipy and pydantic too
    # (they cost up to 0.2 s at 10k features before this).
    # The compiled kernels (the planner's search, the core's index), compiled or loaded from numba's
    # cache before the first request.
    ston_plan.warm()
    ston_core.warm()
    gc.collect()
    gc.freeze()
    yield
    app.state.runner.close()
    app.state.layers.close()


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(
        lifespan=_lifespan,
        # A redirect to the slash-less path would be built from the Host header.
        redirect_slashes=False,
        docs_url=None,  # served from the package's own assets: routes/docs.py
        redoc_url=None,
        title="STON route service",
        version=package_version(DISTRIBUTION),
        description="Route tightening, smoothing and convex hulls over GeoJSON, by the STON network.",
    )
    app.state.settings = settings
    slots = settings.max_in_flight
    app.state.admission = Admission(
        slots, int(slots * settings.batch_share), settings.max_queue, settings.max_queue_wait_ms / 1e3
    )
    url = settings.database_url.get_secret_value() if settings.database_url else None
    app.state.layers = Layers(
        open_store(settings.data_dir, url),
        settings.layer_cache_bytes,
        settings.mesh_cache_bytes,
        settings.max_mesh_vertices,
        settings.recent_mesh_bytes,
    )
    app.state.jobs = open_jobs(app.state.layers.store, settings.data_dir)
    app.state.runner = Runner(app.state.jobs, settings, app.state.admission, app.state.layers)
    install(app)
    if settings.cors_origins:
        # Only the configured origins, and only the headers the API reads.
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST"],
            allow_headers=["Content-Type", "X-Request-ID"],
            expose_headers=["X-Request-ID", "Retry-After", "Server-Timing"],
        )
    configure_logging()
    app.add_middleware(SecurityHeaders, tile_url=settings.tile_url)
    # Outermost, so the ID and the log line cover CORS and error answers too.
    app.add_middleware(RequestContext)
    app.include_router(health.router)
    app.include_router(page.router)
    app.include_router(docs.router)
    app.mount("/static", page.static_app(), name="static")
    app.mount("/examples", page.examples_app(), name="examples")
    v1 = APIRouter(prefix="/v1")
    v1.include_router(solvers.router)
    v1.include_router(layers.router)
    v1.include_router(batch.router)
    v1.include_router(routing.router)

    @v1.get("", summary="Limits, defaults and library versions in force", tags=["health"])
    async def version_info(request: Request) -> dict[str, Any]:
        return health.info(request.app)

    app.include_router(v1)
    app.include_router(ogc.router)
    app.include_router(processes.router)
    # The unversioned names map clients already call: aliases of the current version.
    app.include_router(solvers.router)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema:
        return app.openapi_schema
    from fastapi.openapi.utils import get_openapi

    doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    doc.setdefault("components", {}).setdefault("schemas", {}).update(_docs.components())
    app.openapi_schema = doc
    return doc


app = create_app()
