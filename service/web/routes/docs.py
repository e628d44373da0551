"""``GET /docs`` and ``/redoc``: Swagger UI and ReDoc from assets shipped in the package.

FastAPI's defaults load both from a CDN, with a favicon and fonts from other
hosts, so they are blank without internet, and start Swagger UI from an
inline script; these pages load nothing from outside the service and run no
inline script, so the Content-Security-Policy of :mod:`service.web.security`
holds for them.
"""

from __future__ import annotations

from fastapi import APIRouter
from starlette.responses import HTMLResponse

from ...problems import problem
from .page import STATIC

router = APIRouter(include_in_schema=False)
_VENDOR = "/static/vendor"
FAVICON = f"{_VENDOR}/swagger-ui/favicon-32x32.png"


def _built(*parts: str) -> None:
    if not (STATIC / "vendor").joinpath(*parts).is_file():
        raise problem("Docs not built", "the docs' libraries are missing: run `make static`")


_SWAGGER = f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>STON route service - API</title>
<link rel="stylesheet" href="{_VENDOR}/swagger-ui/swagger-ui.css">
<link rel="icon" href="{FAVICON}">
</head>
<body>
<div id="swagger-ui"></div>
<script src="{_VENDOR}/swagger-ui/swagger-ui-bundle.js"></script>
<script src="/static/docs.js"></script>
</body>
</html>
"""

_REDOC = f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>STON route service - reference</title>
<link rel="icon" href="{FAVICON}">
<link rel="stylesheet" href="/static/docs.css">
</head>
<body>
<noscript>ReDoc needs JavaScript; the same reference is at /openapi.json.</noscript>
<redoc spec-url="/openapi.json"></redoc>
<script src="{_VENDOR}/redoc/redoc.standalone.js"></script>
</body>
</html>
"""


@router.get("/docs", response_class=HTMLResponse)
async def swagger() -> HTMLResponse:
    _built("swagger-ui", "swagger-ui-bundle.js")
    return HTMLResponse(_SWAGGER)


@router.get("/redoc", response_class=HTMLResponse)
async def redoc() -> HTMLResponse:
    _built("redoc", "redoc.standalone.js")
    return HTMLResponse(_REDOC)
