"""The members every request shares: the body's shape, its options, its deadline and its CRS."""

from __future__ import annotations

import time
from typing import Any

from pydantic import BaseModel, ValidationError

from . import geo
from .problems import Problem, invalid
from .projection import parse_crs
from .settings import Settings

DEFAULT_CRS = "EPSG:4326"  # RFC 7946: GeoJSON without a crs is WGS 84 lon/lat


def options(model: type[BaseModel], raw: Any) -> Any:
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise invalid("/options", "must be an object")
    try:
        return model.model_validate(raw)
    except ValidationError as e:
        errs = [
            {"pointer": "/options/" + "/".join(str(p) for p in err["loc"]), "message": err["msg"]}
            for err in e.errors()
        ]
        detail = "; ".join(f"{x['pointer']}: {x['message']}" for x in errs)
        raise Problem(422, "Invalid request", detail, errors=errs) from None


def body(doc: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(doc, dict):
        raise invalid("", "the body must be a JSON object")
    for k in keys:
        if k not in doc:
            raise invalid(f"/{k}", "is required")
    extra = sorted(set(doc) - {*keys, "crs", "options", "type"})
    if extra:
        raise invalid(f"/{extra[0]}", "is not a known member of the request")
    return doc


def deadline(opts: Any, settings: Settings) -> tuple[float, int]:
    ms = opts.deadline_ms if opts.deadline_ms is not None else settings.default_deadline_ms
    ms = min(ms, settings.max_deadline_ms)
    return time.monotonic() + ms / 1e3, ms


def crs_text(body: dict[str, Any], members: tuple[str, ...]) -> str:
    """The request's CRS: its ``crs``, or a GeoJSON 2008 ``crs`` member of a
    GeoJSON object in it (as GDAL and QGIS write files).  Two that name
    different CRSs are refused, naming both."""
    named: list[tuple[str, str]] = []
    top = body.get("crs")
    if isinstance(top, dict):
        legacy = geo.legacy_crs(body, "")
        if legacy is not None:
            named.append(("/crs", legacy))
    elif top is not None:
        named.append(("/crs", top))
    for m in members:
        legacy = geo.legacy_crs(body[m], f"/{m}")
        if legacy is not None:
            named.append((f"/{m}/crs", legacy))
    if not named:
        return DEFAULT_CRS
    first_ptr, first = named[0]
    crs = parse_crs(first) if first_ptr == "/crs" else _parse_at(first, first_ptr)
    for ptr, text in named[1:]:
        other = _parse_at(text, ptr)
        if not crs.equals(other, ignore_axis_order=True):
            message = (
                f"names {other.to_string()}, but {first_ptr} names {crs.to_string()}; "
                "every coordinate of a request is in one CRS"
            )
            raise Problem(
                422,
                "Conflicting CRS",
                f"{ptr}: {message}",
                errors=[{"pointer": ptr, "message": message}, {"pointer": first_ptr, "message": "conflicts"}],
            )
    return first


def _parse_at(text: str, ptr: str) -> Any:
    try:
        return parse_crs(text)
    except Problem as p:
        raise invalid(ptr, p.errors[0]["message"] if p.errors else p.detail, p.title) from None
