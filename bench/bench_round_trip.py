"""Every answer sent back: how many of the service's own path answers it accepts as routes, and
how far their lengths move.

``python bench/bench_round_trip.py`` writes bench/results/round_trip.json and prints a table, a
row per set of answers, in process (the app without HTTP):

- ``bubenec tighten``: tighten answers along Bubeneč's 35 streets and its route (momepy's
  footprints, EPSG:3857), drawn whole and as bends only;
- ``bubenec route``: the paths (three alternatives each) of 7 plans between street vertices;
- ``examples``: the repository's five examples, in lon/lat;
- ``ocean``: the Pacific (cut at the antimeridian) and the Atlantic (drawn dense) among
  Natural Earth's land;
- ``sea routes`` and ``port pairs``: when searoute is installed (``make searoute``), the answers
  to its voyages of ``bench_searoute.py`` and to 26 voyages between 29 ports, each tightened with
  ``on_crossing: "detour"`` and sent back as drawn; ``not answered`` counts the voyages whose
  first request was refused (a way round the service did not find: the Suez Canal, which
  Natural Earth's land closes, say).

Each answer goes back to ``/v1/tighten`` as the route, with the same obstacles and CRS: a
refusal is counted, and an accepted one gives the relative change of its length.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import shapely

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

from _common import table, write  # noqa: E402

from tests import datasets  # noqa: E402


def _fc(geoms: Any) -> dict[str, Any]:
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": orjson.loads(shapely.to_geojson(g))}
            for g in geoms
        ],
    }


# Ports, a little offshore (searoute takes each to its network), and 26 voyages between them.
PORTS = {
    "Shanghai": (122.5, 30.8), "Singapore": (103.85, 1.2), "Rotterdam": (3.9, 52.0),
    "Los Angeles": (-118.3, 33.6), "Santos": (-46.3, -24.1), "Durban": (31.1, -29.9),
    "Mumbai": (72.7, 18.9), "Sydney": (151.4, -33.9), "Valparaiso": (-71.7, -33.0),
    "Vancouver": (-125.0, 48.5), "Dubai": (55.2, 25.3), "Cape Town": (18.3, -33.9),
    "Lagos": (3.4, 6.3), "Hamburg": (8.3, 54.0), "New York": (-73.8, 40.4), "Colon": (-79.9, 9.4),
    "Tokyo": (139.8, 35.0), "Busan": (129.1, 35.0), "Auckland": (175.0, -36.7),
    "Buenos Aires": (-56.5, -35.0), "Houston": (-94.7, 29.3), "Lisbon": (-9.4, 38.6),
    "Piraeus": (23.5, 37.8), "Jeddah": (39.0, 21.4), "Colombo": (79.8, 6.9),
    "Honolulu": (-157.9, 21.2), "Manila": (120.8, 14.5), "Perth": (115.6, -32.0),
    "St John's": (-52.6, 47.6),
}  # fmt: skip
PORT_PAIRS = [
    ("Shanghai", "Los Angeles"), ("Singapore", "Rotterdam"), ("Santos", "Durban"), ("Mumbai", "Dubai"),
    ("Sydney", "Valparaiso"), ("Vancouver", "Tokyo"), ("Cape Town", "Lagos"), ("Hamburg", "New York"),
    ("Houston", "Colon"), ("Busan", "Honolulu"), ("Auckland", "Sydney"), ("Buenos Aires", "Cape Town"),
    ("Lisbon", "Piraeus"), ("Jeddah", "Colombo"), ("Manila", "Perth"), ("St John's", "Lisbon"),
    ("Tokyo", "Singapore"), ("Dubai", "Durban"), ("Rotterdam", "Lagos"), ("Los Angeles", "Honolulu"),
    ("Houston", "Rotterdam"), ("New York", "Santos"), ("Colombo", "Singapore"), ("Perth", "Durban"),
    ("Manila", "Busan"), ("Piraeus", "Jeddah"),
]  # fmt: skip


def main() -> None:
    from fastapi.testclient import TestClient

    from service.web.app import app

    client = TestClient(app)
    rows: list[dict[str, Any]] = []

    def trip(name: str, answers: list[tuple[dict[str, Any], Any, str | None]]) -> None:
        refused, worst = 0, 0.0
        for answer, obstacles, crs in answers:
            body = {"route": answer, "obstacles": obstacles} | ({"crs": crs} if crs else {})
            r = client.post("/v1/tighten", json=body)
            if r.status_code != 200:
                refused += 1
                continue
            a, b = answer["properties"]["length_m"], r.json()["properties"]["length_m"]
            worst = max(worst, abs(b - a) / a)
        rows.append(
            {"answers": name, "sent back": len(answers), "refused": refused, "largest length change": worst}
        )

    def ok(path: str, body: dict[str, Any]) -> Any:
        r = client.post(path, json=body)
        return r.json() if r.status_code == 200 else None

    buildings, streets = datasets.bubenec()
    city = _fc(buildings)
    answers = []
    for xy in [datasets.bubenec_route(50), *(shapely.get_coordinates(s) for s in streets)]:
        for options in ({}, {"draw": "bends"}):
            route = {"type": "LineString", "coordinates": xy.tolist()}
            got = ok(
                "/v1/tighten", {"route": route, "obstacles": city, "crs": "EPSG:3857", "options": options}
            )
            if got is not None:  # a street drawn through a building is refused, rightly: no answer
                answers.append((got, city, "EPSG:3857"))
    trip("bubenec tighten", answers)

    rng = np.random.default_rng(3)
    vertices = shapely.get_coordinates(streets)
    answers = []
    for _ in range(7):
        a, b = vertices[rng.integers(len(vertices))], vertices[rng.integers(len(vertices))]
        body = {"from": a.tolist(), "to": b.tolist(), "obstacles": city, "crs": "EPSG:3857"}
        got = ok("/v1/route", body | {"options": {"alternatives": 3}})
        answers += [(f, city, "EPSG:3857") for f in (got or {}).get("features", [])]
    trip("bubenec route", answers)

    answers = []
    for name in ("buildings", "scattered", "winding", "terrace", "osm-finland"):
        d = HERE.parent / "examples" / name
        route, obstacles = (json.loads((d / f).read_text()) for f in ("route.geojson", "obstacles.geojson"))
        got = ok("/v1/tighten", {"route": route, "obstacles": obstacles})
        answers += [(got, obstacles, None)] if got is not None else []
    trip("examples", answers)

    import pyogrio.raw

    _, _, wkb, _ = pyogrio.raw.read(datasets.path("naturalearth"))
    land = _fc(shapely.from_wkb(wkb))
    pacific = [[141.0, 34.5], [165.0, 42.0], [-170.0, 47.0], [-145.0, 48.0], [-125.5, 47.5]]
    atlantic = [[-9.8, 38.6], [-30.0, 40.0], [-60.0, 38.0], [-73.0, 39.8]]
    answers = []
    for coords in (pacific, atlantic):
        got = ok("/v1/tighten", {"route": {"type": "LineString", "coordinates": coords}, "obstacles": land})
        answers += [(got, land, None)] if got is not None else []
    trip("ocean", answers)

    if importlib.util.find_spec("searoute") is None:
        print("searoute is not installed (make searoute): no sea routes")
    else:
        import bench_searoute

        wet = shapely.union_all(shapely.from_wkb(wkb))
        shapely.prepare(wet)
        for name, voyages in (
            ("sea routes", list(bench_searoute.VOYAGES.values())),
            ("port pairs", [(list(PORTS[a]), list(PORTS[b])) for a, b in PORT_PAIRS]),
        ):
            answers, unanswered = [], 0
            for a, b in voyages:
                coords, _ = bench_searoute.searoute_route(a, b, wet)
                route = {"type": "LineString", "coordinates": coords}
                got = ok(
                    "/v1/tighten", {"route": route, "obstacles": land, "options": {"on_crossing": "detour"}}
                )
                answers += [(got, land, None)] if got is not None else []
                unanswered += got is None
            trip(name, answers)
            rows[-1]["not answered"] = unanswered

    columns = ["answers", "sent back", "refused", "largest length change", "not answered"]
    print(table(rows, columns))
    print("wrote", write("round_trip", rows))


if __name__ == "__main__":
    main()
