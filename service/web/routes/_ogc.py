"""What OGC API – Features and Processes share under ``/ogc``: their query parameters, content
negotiation, and the HTML page of any answer.

Every resource answers JSON, or HTML when ``f=html`` or a browser's ``Accept`` asks for it
(:func:`answer`); the page comes from ``templates/page.html``, autoescaped.  A query parameter a
resource does not take, or one malformed, is a 400 naming it (:func:`query`, Part 1's
/req/core/query-param-unknown); :data:`QUERY` is the one home of what each parameter is, for the
checks and the OpenAPI document alike.  :mod:`.ogc` (features) and :mod:`.processes` sit on top.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import jinja2
import orjson
from fastapi import Request
from starlette.responses import Response

from ...layers.store import MAX_ROW
from ...problems import Problem, problem
from ..runner import GEOJSON
from ._docs import problem_spec

CRS84 = "http://www.opengis.net/def/crs/OGC/1.3/CRS84"
EPSG_4326 = "http://www.opengis.net/def/crs/EPSG/0/4326"
EPSG_3857 = "http://www.opengis.net/def/crs/EPSG/0/3857"
CRSS = (CRS84, EPSG_4326, EPSG_3857)
SHORT = {"OGC:CRS84": CRS84, "EPSG:4326": EPSG_4326, "EPSG:3857": EPSG_3857}

JSON = "application/json"
F_FORMS = {"json", "geojson", "application/json", GEOJSON, "html", "text/html"}
HTML = "text/html"
WHOLE = re.compile(r"-?[0-9]{1,19}")  # a query's whole number: digits, no sign but minus, no spaces
_NUMBER = r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?"
BBOX = re.compile(rf"{_NUMBER}(?:,{_NUMBER}){{3}}(?:,{_NUMBER},{_NUMBER})?")  # four numbers, or six
CRS_FORMS = sorted({*CRSS, *SHORT, *(f"[{k}]" for k in SHORT)})

# Every query parameter a resource here takes, as the OpenAPI document gives it: one home for what
# :func:`query` lets through and what the document says (``params`` makes the document's part).
QUERY: dict[str, dict[str, Any]] = {
    "f": {
        "description": "the answer's format: json (the default) or html",
        "schema": {"type": "string", "enum": sorted(F_FORMS)},
    },
    "limit": {
        "description": "at most this many items (past the most a page holds, the most)",
        "schema": {"type": "integer", "minimum": 1, "maximum": MAX_ROW},
    },
    "bbox": {
        "description": "the items meeting this box: min x, min y, max x, max y (or six numbers, "
        "with heights), in bbox-crs's axis order; west past east crosses the antimeridian",
        "schema": {"type": "string", "pattern": f"^{BBOX.pattern}$"},
    },
    "bbox-crs": {
        "description": "bbox's CRS (default CRS84)",
        "schema": {"type": "string", "enum": CRS_FORMS},
    },
    "crs": {
        "description": "the answer's CRS (default CRS84)",
        "schema": {"type": "string", "enum": CRS_FORMS},
    },
    "datetime": {
        "description": "accepted, and met by every item: layers have no time",
        "schema": {"type": "string"},
    },
    "after": {
        "description": "the page after this row (what a next link carries)",
        "schema": {"type": "integer", "minimum": -1, "maximum": MAX_ROW},
    },
    "before": {
        "description": "the page before this row (what a prev link carries)",
        "schema": {"type": "integer", "minimum": 0, "maximum": MAX_ROW},
    },
    "version": {
        "description": "the layer version paged (what next and prev links carry); 409 once it is gone",
        "schema": {"type": "string"},
    },
}
ITEMS_PARAMS = ("bbox", "bbox-crs", "crs", "limit", "after", "before", "version", "datetime", "f")
F_ONLY = ("f",)
FEATURE_PARAMS = ("crs", "f")
LIST_PARAMS = ("f", "limit")


def params(names: tuple[str, ...]) -> dict[str, Any]:
    """The OpenAPI document's ``parameters`` for a resource taking the query parameters ``names``."""
    return {"parameters": [{"name": n, "in": "query", "required": False, **QUERY[n]} for n in names]}


BAD: dict[int | str, dict[str, Any]] = {400: problem_spec("An unknown or malformed query parameter, named")}


def base_url(request: Request) -> str:
    public = request.app.state.settings.public_url
    return (public or str(request.base_url)).rstrip("/") + "/ogc"


def bad(parameter: str, message: str) -> Problem:
    return problem(
        "Invalid parameter",
        f"{parameter}: {message}",
        errors=[{"parameter": parameter, "message": message}],
    )


def query(request: Request, allowed: tuple[str, ...]) -> dict[str, str]:
    """The query parameters, each once; 400 for one this resource does not know (Part 1,
    /req/core/query-param-unknown)."""
    out: dict[str, str] = {}
    for k, v in request.query_params.multi_items():
        if k not in allowed:
            raise bad(k, f"not a parameter of this resource; it takes {', '.join(sorted(allowed))}")
        if k in out:
            raise bad(k, "given twice")
        out[k] = v
    if "f" in out and out["f"] not in F_FORMS:
        raise bad("f", f"{out['f'][:40]!r}: this service answers json or html (f=json, f=html)")
    return out


def wants_html(request: Request) -> bool:
    """``f=html``, or no ``f`` and an Accept that puts HTML before any JSON (a browser's)."""
    f = request.query_params.get("f")
    if f is not None:
        return f in ("html", HTML)
    accept = request.headers.get("accept", "").lower()
    at = accept.find("text/html")
    return at >= 0 and all(not (0 <= accept.find(j) < at) for j in ("json",))


def answer(request: Request, doc: Any, title: str, media: str = JSON, **headers: str) -> Response:
    """``doc`` as JSON, or as a page for a browser."""
    if wants_html(request):
        return Response(page(title, doc), media_type=HTML, headers=headers)
    return Response(orjson.dumps(doc), media_type=media, headers=headers)


_PAGES = jinja2.Environment(
    loader=jinja2.FileSystemLoader(Path(__file__).resolve().parents[1] / "templates"),
    autoescape=True,
    keep_trailing_newline=True,
)
LISTS = ("collections", "processes", "jobs")  # the lists a page shows each item of, with its link
MAX_COLUMNS = 12  # of a page's table of features: its properties beyond these are in the JSON


def page(title: str, doc: Any) -> str:
    """An HTML page of a JSON document: its title and description, its links, its lists, its
    features as a table, and the document itself (``templates/page.html``, autoescaped)."""
    d = doc if isinstance(doc, dict) else {}
    links = [
        {
            "href": str(ln.get("href", "")),
            "text": str(ln.get("title") or ln.get("rel") or ln.get("href", "")),
            "rel": str(ln.get("rel", "")),
            "type": str(ln.get("type", "")),
        }
        for ln in d.get("links") or []
    ]
    lists = [
        {
            "heading": key.title(),
            "entries": [
                {
                    "href": next((ln["href"] for ln in it.get("links", []) if ln.get("rel") == "self"), ""),
                    "name": str(it.get("title") or it.get("id") or it.get("jobID")),
                    "more": str(it.get("description") or it.get("status") or ""),
                }
                for it in d[key]
            ],
        }
        for key in LISTS
        if isinstance(d.get(key), list)
    ]
    return _PAGES.get_template("page.html").render(
        title=title,
        heading=str(d.get("title", title)) if isinstance(doc, dict) else title,
        description=str(d["description"]) if d.get("description") else None,
        links=links,
        lists=lists,
        features=_features_table(d["features"]) if isinstance(d.get("features"), list) else None,
        json=orjson.dumps(doc, option=orjson.OPT_INDENT_2).decode(),
    )


def _features_table(features: list[Any]) -> dict[str, Any]:
    """The head and rows of a table of features: id, geometry type, and their first properties."""
    keys: list[str] = []
    for f in features:
        for k in f.get("properties") or {}:
            if k not in keys and len(keys) < MAX_COLUMNS:
                keys.append(k)
    rows = []
    for f in features:
        props = f.get("properties") or {}
        geom = (f.get("geometry") or {}).get("type", "")
        rows.append([str(f.get("id", "")), geom, *(str(props.get(k, "")) for k in keys)])
    return {"head": ["id", "geometry", *keys], "rows": rows}


def whole_number(q: dict[str, str], key: str, low: int, high: int) -> int | None:
    if key not in q:
        return None
    if not WHOLE.fullmatch(q[key]):
        raise bad(key, f"{q[key][:40]!r} is not a whole number")
    v = int(q[key])
    if not low <= v <= high:
        raise bad(key, f"must be from {low} to {high}")
    return v
