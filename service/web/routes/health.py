"""Liveness, readiness and the limits in force."""

from __future__ import annotations

from typing import Any

import anyio
import numpy as np
import pyproj
import scipy
import shapely
from fastapi import APIRouter, FastAPI, Request

import ston_core

from ...pipeline.options import SmoothOptions, TightenOptions
from ...settings import Settings
from ...units import LONLAT_CRS
from ..schemas import Health, Ready

router = APIRouter(tags=["health"])


# HEAD too, for load balancers that probe with it; it is GET without a body.
@router.head("/healthz", include_in_schema=False)
@router.get("/healthz", summary="Liveness: the process answers")
async def healthz() -> Health:
    return Health(status="ok")


@router.head("/readyz", include_in_schema=False)
@router.get("/readyz", summary="Readiness: the solver is importable and settings load")
async def readyz(request: Request) -> Ready:
    """Degraded, not unready, when the layer store is unreachable: requests
    with inline obstacles are still served, and layer requests answer 503."""
    state = await anyio.to_thread.run_sync(request.app.state.layers.store.state)
    return Ready(status="ready" if state["ok"] else "degraded", ston_core=ston_core.__version__, layers=state)


def _default(model: type[TightenOptions], name: str) -> Any:
    return model.model_fields[name].default


def info(app: FastAPI) -> dict[str, Any]:
    """What ``GET /v1`` answers: the app's own limits, the option models' defaults, and its routes."""
    s: Settings = app.state.settings
    # From the API's own description: routers included whole keep their routes to themselves.
    paths = sorted(p for p in app.openapi()["paths"] if p.startswith("/v1/"))
    return {
        "version": "v1",
        "endpoints": [p for p in paths if "{" not in p],
        "limits": {
            "max_body_bytes": s.max_body_bytes,
            "max_obstacle_vertices": s.max_obstacle_vertices,
            "max_route_vertices": s.max_route_vertices,
            "default_deadline_ms": s.default_deadline_ms,
            "max_deadline_ms": s.max_deadline_ms,
            "max_in_flight": s.max_in_flight,
        },
        "defaults": {
            "crs": LONLAT_CRS,
            "beta": _default(TightenOptions, "beta"),
            "T": _default(TightenOptions, "T"),
            "epsilon": _default(TightenOptions, "epsilon"),
            "smooth_epsilon": _default(SmoothOptions, "epsilon"),
        },
        "versions": {
            "ston_core": ston_core.__version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "shapely": shapely.__version__,
            "geos": shapely.geos_version_string,
            "pyproj": pyproj.__version__,
            "proj": pyproj.proj_version_str,
        },
    }
