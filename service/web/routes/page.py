"""``GET /``: the map page, its static files (Leaflet shipped in the package) and the examples."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import jinja2
from fastapi import APIRouter, Request
from fastapi.staticfiles import StaticFiles
from starlette.responses import HTMLResponse

from ...problems import problem

STATIC = Path(__file__).resolve().parents[2] / "static"


def examples_dir() -> Path:
    """The examples: the repository's own folder when run from a checkout, else the packaged copy."""
    repo = Path(__file__).resolve().parents[3] / "examples"
    return repo if repo.is_dir() else STATIC / "examples"


router = APIRouter(include_in_schema=False)


@lru_cache(maxsize=4)
def _page(tile_url: str, attribution: str) -> str:
    """``static/index.html`` with the server's tiles in it, autoescaped."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(STATIC), autoescape=True, keep_trailing_newline=True
    )
    return env.get_template("index.html").render(TILE_URL=tile_url, TILE_ATTRIBUTION=attribution)


@router.get("/", response_class=HTMLResponse)
async def page(request: Request) -> HTMLResponse:
    if not (STATIC / "vendor" / "leaflet" / "leaflet.js").is_file():
        raise problem("Map page not built", "the page's libraries are missing: run `make static`")
    settings = request.app.state.settings
    return HTMLResponse(_page(settings.tile_url or "", settings.tile_attribution or ""))


def static_app() -> StaticFiles:
    return StaticFiles(directory=STATIC, check_dir=False)


def examples_app() -> StaticFiles:
    return StaticFiles(directory=examples_dir(), check_dir=False)
