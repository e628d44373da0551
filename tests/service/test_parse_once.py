"""A request's CRS is parsed once and its route taken to lon/lat once, whatever the stages that follow.

Every binding of :func:`service.geo.projection.parse_crs` and
:func:`~service.geo.projection.to_lonlat` in the service's modules is
wrapped with a counter, and :meth:`~service.geo.projection.Working.forward`
counts the calls that carry the route's first vertex.
"""

from __future__ import annotations

import sys
from collections import Counter
from typing import Any

import numpy as np
import pytest
from pyproj import Transformer

import ston_plan
from service.geo import projection
from service.pipeline import batch, stages
from service.settings import Settings

ROUTE_LL = [[13.3880, 52.5160], [13.3900, 52.5172], [13.3920, 52.5160]]
BLOCK_LL = [
    [13.3895, 52.5155],
    [13.3905, 52.5155],
    [13.3905, 52.5166],
    [13.3895, 52.5166],
    [13.3895, 52.5155],
]


def _in(crs: str, coords: list[list[float]]) -> list[list[float]]:
    t = Transformer.from_crs(4326, crs, always_xy=True)
    return [list(t.transform(x, y)) for x, y in coords]


def _body(crs: str) -> dict[str, Any]:
    return {
        "crs": crs,
        "route": {"type": "LineString", "coordinates": _in(crs, ROUTE_LL)},
        "obstacles": {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "properties": {},
                    "geometry": {"type": "Polygon", "coordinates": [_in(crs, BLOCK_LL)]},
                }
            ],
        },
    }


@pytest.fixture
def counted(monkeypatch: pytest.MonkeyPatch) -> tuple[Counter[str], list[np.ndarray]]:
    """Counts of parse_crs and to_lonlat calls, and the first rows of every forward projection."""
    calls: Counter[str] = Counter()
    forwarded: list[np.ndarray] = []
    parse, lonlat, forward = projection.parse_crs, projection.to_lonlat, projection.Working.forward

    def parse_counted(text: object) -> Any:
        calls["parse_crs"] += 1
        return parse(text)

    def lonlat_counted(crs: Any, coords: np.ndarray, where: Any) -> np.ndarray:
        calls["to_lonlat rows"] += len(coords)
        calls["to_lonlat"] += 1
        return lonlat(crs, coords, where)

    def forward_counted(self: Any, xy: np.ndarray, ll: np.ndarray | None = None) -> np.ndarray:
        forwarded.append(np.asarray(xy)[:1].copy())
        return forward(self, xy, ll)

    for name, mod in list(sys.modules.items()):
        if name.startswith("service"):
            if getattr(mod, "parse_crs", None) is parse:
                monkeypatch.setattr(mod, "parse_crs", parse_counted)
            if getattr(mod, "to_lonlat", None) is lonlat:
                monkeypatch.setattr(mod, "to_lonlat", lonlat_counted)
    monkeypatch.setattr(projection.Working, "forward", forward_counted)
    return calls, forwarded


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:25833", "EPSG:3857"])
def test_one_tighten_parses_its_crs_once_and_takes_its_route_to_lonlat_once(counted, crs):
    calls, forwarded = counted
    body = _body(crs)
    feature = stages.tighten(body, stages.Call(Settings()))
    assert feature["properties"]["length_m"] > 0
    assert calls["parse_crs"] == 1
    # One pass to lon/lat for the route, one for the obstacles: three route vertices, five of the ring.
    assert calls["to_lonlat"] == 2 and calls["to_lonlat rows"] == 3 + 5
    first = np.array(body["route"]["coordinates"][:1])
    assert sum(bool(np.array_equal(f, first)) for f in forwarded) == 1  # into the plane once


def test_a_batch_parses_its_crs_once_for_every_route(counted):
    calls, _ = counted
    body = _body("EPSG:25833")
    route = {"type": "Feature", "properties": {}, "geometry": body["route"]}
    doc = {
        "routes": {"type": "FeatureCollection", "features": [route] * 4},
        "obstacles": body["obstacles"],
        "crs": body["crs"],
    }
    b = batch.parse(doc, "tighten", Settings())
    answers = [a for a in batch.run(b, Settings(), None, stop=lambda: False) if a.get("geometry")]
    assert len(answers) == 4 and all(a["properties"].get("length_m") for a in answers)
    assert calls["parse_crs"] == 1
    # The shared obstacles went to lon/lat once, at the batch's parse; each route once, at its own.
    assert calls["to_lonlat"] == 1 + 4


def test_a_batch_of_plans_parses_its_crs_and_obstacles_once(counted):
    calls, _ = counted
    body = _body("EPSG:25833")
    line = body["route"]["coordinates"]
    ends = {"type": "MultiPoint", "coordinates": [line[0], line[-1]]}
    route = {"type": "Feature", "properties": {}, "geometry": ends}
    doc = {
        "routes": {"type": "FeatureCollection", "features": [route] * 3},
        "obstacles": body["obstacles"],
        "crs": body["crs"],
    }
    b = batch.parse(doc, "route", Settings())
    answers = [a for a in batch.run(b, Settings(), None, stop=lambda: False) if a.get("geometry")]
    assert len(answers) == 3 and all(a["properties"].get("length_m") for a in answers)
    assert calls["parse_crs"] == 1
    # The obstacles' ring (5 rows) went to lon/lat once, at the batch's parse.  Each plan took its
    # two ends to lon/lat for its corridor, and the corridor's ring (its corners and the two ends)
    # for its fetch.
    assert calls["to_lonlat"] == 1 + 3 * 2
    assert calls["to_lonlat rows"] == 5 + 3 * (2 + ston_plan.ELLIPSE_SIDES + 2)


def test_the_counter_sees_a_second_parse(counted):
    calls, _ = counted
    from service.pipeline import request

    request.crs({"crs": "EPSG:3857"}, ())
    projection.parse_crs("EPSG:3857")  # the module's own binding is wrapped too
    assert calls["parse_crs"] == 2
