"""``GET /docs`` and ``/redoc``: Swagger UI and ReDoc from assets shipped in the package.

FastAPI's defaults load both from a CDN, with a favicon and fonts from other
hosts, so they are blank without internet; these pages load nothing from
outside the service.
"""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from starlette.responses import HTMLResponse

from ..problems import Problem
from .page import STATIC

router = APIRouter(include_in_schema=False)
_VENDOR = "/static/vendor"
FAVICON = f"{_VENDOR}/swagger-ui/favicon-32x32.png"


def _built(*parts: str) -> None:
    if not (STATIC / "vendor").joinpath(*parts).is_file():
        raise Problem(503, "Docs not built", "the docs' libraries are missing: run `make static`")


@router.get("/docs", response_class=HTMLResponse)
async def swagger() -> HTMLResponse:
    _built("swagger-ui", "swagger-ui-bundle.js")
    return get_swagger_ui_html(
        openapi_url="/openapi.json",
        title="STON route service - API",
        swagger_js_url=f"{_VENDOR}/swagger-ui/swagger-ui-bundle.js",
        swagger_css_url=f"{_VENDOR}/swagger-ui/swagger-ui.css",
        swagger_favicon_url=FAVICON,
        # Swagger UI's online validator is another host: never asked.
        swagger_ui_parameters={"validatorUrl": None},
    )


@router.get("/redoc", response_class=HTMLResponse)
async def redoc() -> HTMLResponse:
    _built("redoc", "redoc.standalone.js")
    return get_redoc_html(
        openapi_url="/openapi.json",
        title="STON route service - reference",
        redoc_js_url=f"{_VENDOR}/redoc/redoc.standalone.js",
        redoc_favicon_url=FAVICON,
        with_google_fonts=False,
    )
