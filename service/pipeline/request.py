"""The members every request shares: the body's shape, its options, its deadline and its CRS."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ValidationError
from pyproj import CRS

from ..errors import BadCRS
from ..geo import geojson
from ..geo.projection import parse_crs
from ..problems import at_pointers, from_service, invalid, problem
from ..settings import Settings
from ..units import LONLAT_CRS
from .clock import TimeBudget


def options(model: type[BaseModel], raw: Any) -> Any:
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise invalid("/options", "must be an object")
    try:
        return model.model_validate(raw)
    except ValidationError as e:
        raise at_pointers(e.errors(), "/options") from None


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


def budget(
    opts: Any, settings: Settings, within: TimeBudget | None = None, since: float | None = None
) -> TimeBudget:
    """The request's time budget, from ``since`` (None: now): its ``deadline_ms`` or the default, capped."""
    return TimeBudget.asked(
        opts.deadline_ms, settings.default_deadline_ms, settings.max_deadline_ms, within, since
    )


def crs(body: dict[str, Any], members: tuple[str, ...]) -> CRS:
    """The request's CRS, parsed once: its ``crs``, or a GeoJSON 2008 ``crs``
    member of a GeoJSON object in it (as GDAL and QGIS write files).  Two that
    name different CRSs are refused, naming both.  ``CRS.srs`` keeps the
    name as the request gave it."""
    named: list[tuple[str, str]] = []
    top = body.get("crs")
    if isinstance(top, dict):
        legacy = geojson.legacy_crs(body, "")
        if legacy is not None:
            named.append(("/crs", legacy))
    elif top is not None:
        named.append(("/crs", top))
    for m in members:
        legacy = geojson.legacy_crs(body[m], f"/{m}")
        if legacy is not None:
            named.append((f"/{m}/crs", legacy))
    return one_crs(named)


def one_crs(named: list[tuple[str, str]]) -> CRS:
    """The CRS each of ``named`` (pointer, CRS text) names, refused unless they are one; CRS84 when
    there are none."""
    if not named:
        return parse_crs(LONLAT_CRS)
    first_ptr, first = named[0]
    crs = _parse_at(first, first_ptr)
    for ptr, text in named[1:]:
        other = _parse_at(text, ptr)
        if not crs.equals(other, ignore_axis_order=True):
            message = (
                f"names {other.to_string()}, but {first_ptr} names {crs.to_string()}; "
                "every coordinate of a request is in one CRS"
            )
            raise problem(
                "Conflicting CRS",
                f"{ptr}: {message}",
                errors=[{"pointer": ptr, "message": message}, {"pointer": first_ptr, "message": "conflicts"}],
            )
    return crs


def _parse_at(text: str, ptr: str) -> CRS:
    """The CRS ``text`` names, or the problem with it said at ``ptr``, where the body names it."""
    try:
        return parse_crs(text)
    except BadCRS as e:
        raise from_service(e, ptr) from None
