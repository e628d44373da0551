"""Liveness, readiness and the limits in force."""

from __future__ import annotations

from typing import Any

import anyio
import numpy as np
import pyproj
import scipy
import shapely
from fastapi import APIRouter, Request

import ston_core

from ..schemas import Health, Ready
from ..settings import get_settings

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


def info() -> dict[str, Any]:
    s = get_settings()
    return {
        "version": "v1",
        "endpoints": [
            "/v1/tighten",
            "/v1/smooth",
            "/v1/hull",
            "/v1/layers",
            "/v1/tighten/batch",
            "/v1/smooth/batch",
        ],
        "limits": {
            "max_body_bytes": s.max_body_bytes,
            "max_obstacle_vertices": s.max_obstacle_vertices,
            "max_route_vertices": s.max_route_vertices,
            "default_deadline_ms": s.default_deadline_ms,
            "max_deadline_ms": s.max_deadline_ms,
            "max_in_flight": s.max_in_flight,
        },
        "defaults": {"crs": "EPSG:4326", "beta": 0.01, "T": 5000, "epsilon": 1e-5, "smooth_epsilon": 1e-3},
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
