"""OGC API – Features against a real uvicorn on both stores, read by GDAL's OAPIF driver and OWSLib.

The layers are data no one here drew: Natural Earth's 177 countries (with
their properties; geopandas' copy) and Bubeneč's 144 building footprints
(momepy's).  The conformance checks follow the abstract test suites of
OGC 17-069r4 (Part 1) and 18-058r1 (Part 2); each names its test.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from urllib.parse import parse_qs, urlsplit

import httpx
import numpy as np
import orjson
import pyogrio
import pyogrio.raw
import pytest
import shapely
from pyproj import Transformer

from service.web.routes.ogc import CRS84, EPSG_3857, EPSG_4326

from .. import datasets
from ..service._server import start

TOKEN = "ogc-test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def _countries() -> bytes:
    _, _, wkb, fields = pyogrio.raw.read(datasets.path("naturalearth"))
    names = pyogrio.read_info(datasets.path("naturalearth"))["fields"]
    feats = []
    for g, *vals in zip(shapely.from_wkb(wkb), *fields, strict=True):
        props = {n: (v.item() if hasattr(v, "item") else v) for n, v in zip(names, vals, strict=True)}
        feats.append(
            {"type": "Feature", "geometry": orjson.loads(shapely.to_geojson(g)), "properties": props}
        )
    return orjson.dumps({"type": "FeatureCollection", "features": feats})


def _buildings() -> bytes:
    b, _ = datasets.bubenec()
    ll = shapely.transform(b, Transformer.from_crs(3857, 4326, always_xy=True).transform, interleaved=False)
    feats = [
        {
            "type": "Feature",
            "id": f"b{i}",
            "geometry": orjson.loads(shapely.to_geojson(g)),
            "properties": {"n": i},
        }
        for i, g in enumerate(ll)
    ]
    return orjson.dumps({"type": "FeatureCollection", "features": feats})


@pytest.fixture(scope="module", params=["geopackage", "postgis"])
def server(request):
    env = {"STON_ADMIN_TOKEN": TOKEN, "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-ogc-")}
    if request.param == "postgis":
        env["STON_DATABASE_URL"] = request.getfixturevalue("postgres").url
    srv = start(env)
    for meta in httpx.get(f"{srv.base}/v1/layers").json()["layers"]:
        httpx.delete(f"{srv.base}/v1/layers/{meta['name']}", headers=AUTH, timeout=30)
    for name, body in (("countries", _countries()), ("buildings", _buildings())):
        r = httpx.put(
            f"{srv.base}/v1/layers/{name}",
            content=body,
            headers={**AUTH, "Content-Type": "application/geo+json"},
            timeout=60,
        )
        assert r.status_code == 201, r.text
    srv.ogc = srv.base + "/ogc"
    yield srv
    srv.stop()


def _stored(base: str, name: str) -> list[dict]:
    """Every stored feature of the layer, through the /v1 API's own pages."""
    out, url = [], f"{base}/v1/layers/{name}/features?limit=50"
    while url:
        doc = httpx.get(url).json()
        out += doc["features"]
        nxt = [lk["href"] for lk in doc["links"] if lk["rel"] == "next"]
        url = base + nxt[0] if nxt else None
    return out


# -- the abstract test suite, Part 1 (Core, GeoJSON) and Part 2 (CRS) --


def test_landing_page_and_conformance(server):
    # /conf/core/root-op, /conf/core/root-success: the landing page links the API, conformance and data.
    r = httpx.get(server.ogc)
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/json")
    rels = {lk["rel"]: lk for lk in r.json()["links"]}
    assert {"self", "service-desc", "conformance", "data"} <= rels.keys()
    assert httpx.get(rels["service-desc"]["href"]).json()["paths"]
    # /conf/core/conformance-op, /conf/core/conformance-success
    conf = httpx.get(rels["conformance"]["href"]).json()["conformsTo"]
    for c in (
        "ogcapi-features-1/1.0/conf/core",
        "ogcapi-features-1/1.0/conf/geojson",
        "ogcapi-features-2/1.0/conf/crs",
    ):
        assert f"http://www.opengis.net/spec/{c}" in conf
    # /conf/core/api-definition-op: the API definition names every path of the OGC API.
    paths = httpx.get(rels["service-desc"]["href"]).json()["paths"]
    for p in (
        "/ogc",
        "/ogc/conformance",
        "/ogc/collections",
        "/ogc/collections/{name}",
        "/ogc/collections/{name}/items",
        "/ogc/collections/{name}/items/{feature_id}",
    ):
        assert p in paths, p


def test_the_document_gives_every_query_parameter_each_resource_takes(server):
    """Each OGC resource's query parameters are in the OpenAPI document, with their schemas: a
    parameter the document does not give is refused (/conf/core/query-param-unknown), and one it
    gives is taken, in the forms its schema allows."""
    doc = httpx.get(server.base + "/openapi.json").json()
    given = {
        p: {q["name"] for q in op["get"].get("parameters", []) if q["in"] == "query"}
        for p, op in doc["paths"].items()
        if p.startswith("/ogc") and "get" in op
    }
    assert given["/ogc/collections/{name}/items"] == {
        "bbox", "bbox-crs", "crs", "limit", "after", "before", "version", "datetime", "f",
    }  # fmt: skip
    assert given["/ogc/collections/{name}/items/{feature_id}"] == {"crs", "f"}
    assert given["/ogc/processes"] == given["/ogc/jobs"] == {"f", "limit"}
    assert all(given[p] == {"f"} for p in ("/ogc", "/ogc/conformance", "/ogc/collections"))
    items = server.ogc + "/collections/countries/items"
    for params in ({"crs": "[EPSG:4326]"}, {"bbox": "5,45,0,15,55,100"}, {"bbox": "-1e1,4.5e1,15,55"}):
        assert httpx.get(items, params=params).status_code == 200, params
    assert len(httpx.get(server.ogc + "/processes", params={"limit": 2}).json()["processes"]) == 2


def test_collections(server):
    # /conf/core/fc-md-op, /conf/core/fc-md-success, /conf/core/fc-md-links, /conf/core/fc-md-extent
    doc = httpx.get(server.ogc + "/collections").json()
    assert any(lk["rel"] == "self" for lk in doc["links"])
    by_id = {c["id"]: c for c in doc["collections"]}
    assert {"countries", "buildings"} <= by_id.keys()
    for name, c in by_id.items():
        assert any(lk["rel"] == "items" and lk["type"] == "application/geo+json" for lk in c["links"])
        (bbox,) = c["extent"]["spatial"]["bbox"]
        assert -180 <= bbox[0] <= bbox[2] <= 180 and -90 <= bbox[1] <= bbox[3] <= 90
        # /conf/crs/crs-list, /conf/crs/storageCrs-valid-uri
        assert CRS84 in c["crs"] and c["storageCrs"] in c["crs"]
        one = httpx.get(f"{server.ogc}/collections/{name}")
        assert one.status_code == 200 and one.json()["id"] == name and one.headers["etag"]
        assert (
            httpx.get(
                f"{server.ogc}/collections/{name}", headers={"If-None-Match": one.headers["etag"]}
            ).status_code
            == 304
        )
    # /conf/core/fc-md-items: an unknown collection is 404.
    assert httpx.get(server.ogc + "/collections/nowhere").status_code == 404


def test_items_limit_links_and_numbers(server):
    # /conf/core/fc-op, /conf/core/fc-response, /conf/geojson/content
    r = httpx.get(server.ogc + "/collections/countries/items", params={"limit": 7})
    assert r.status_code == 200 and r.headers["content-type"] == "application/geo+json"
    doc = r.json()
    assert doc["type"] == "FeatureCollection" and len(doc["features"]) == 7
    # /conf/core/fc-numberReturned, /conf/core/fc-numberMatched
    assert doc["numberReturned"] == 7 and doc["numberMatched"] == 177
    rels = {lk["rel"] for lk in doc["links"]}
    assert {"self", "next", "collection"} <= rels and "prev" not in rels
    # /conf/core/fc-limit-response-1: a limit above the maximum is taken as the maximum, not refused.
    big = httpx.get(server.ogc + "/collections/countries/items", params={"limit": 10**6})
    assert big.status_code == 200 and big.json()["numberReturned"] == 177
    # /conf/crs/fc-md-crs-list … /conf/crs/ogc-crs-header: Content-Crs names the CRS of the answer.
    assert r.headers["content-crs"] == f"<{CRS84}>"
    # /conf/core/query-param-unknown and /conf/core/query-param-invalid: 400, with the parameter named.
    for params in (
        {"colour": "red"},
        {"limit": "ten"},
        {"limit": 0},
        {"bbox": "1,2,3"},
        {"crs": "EPSG:27700"},
        {"bbox": "5,52,10,50"},  # south above north (west above east spans the antimeridian)
        {"bbox-crs": "urn:nowhere"},
        # What the document's patterns refuse, the server refuses: numbers as JSON writes them.
        {"limit": "1_000"},
        {"limit": " 7"},
        {"bbox": "5, 45, 15, 55"},
        {"bbox": "5,45,15,inf"},
        {"crs": "[[EPSG:4326]]"},
        {"crs": "[http://www.opengis.net/def/crs/EPSG/0/4326]"},
    ):
        bad = httpx.get(server.ogc + "/collections/countries/items", params=params)
        assert bad.status_code == 400, (params, bad.text)
        assert bad.json()["errors"][0]["parameter"] in params, bad.json()
    # datetime applies to no stored layer: accepted, and every feature matches.
    assert (
        httpx.get(
            server.ogc + "/collections/countries/items", params={"datetime": "2020-01-01T00:00:00Z"}
        ).json()["numberReturned"]
        == 10
    )


def test_next_and_prev_walk_the_layer_exactly_once(server):
    stored = _stored(server.base, "countries")
    pages, url = [], server.ogc + "/collections/countries/items?limit=40"
    while url:
        doc = httpx.get(url).json()
        pages.append(doc)
        nxt = [lk["href"] for lk in doc["links"] if lk["rel"] == "next"]
        url = nxt[0] if nxt else None
    ids = [f["id"] for p in pages for f in p["features"]]
    assert ids == list(range(177)) and len(pages) == 5
    assert [f["properties"] for p in pages for f in p["features"]] == [f["properties"] for f in stored]
    # prev from each page gives the page before it, exactly.
    for before, page in itertools.pairwise(pages):
        (prev,) = [lk["href"] for lk in page["links"] if lk["rel"] == "prev"]
        back = httpx.get(prev).json()
        assert [f["id"] for f in back["features"]] == [f["id"] for f in before["features"]]
    # With a bbox, pages hold only what meets it, and numberMatched is left out (it is not cheap).
    europe = httpx.get(
        server.ogc + "/collections/countries/items", params={"bbox": "5,45,15,55", "limit": 100}
    ).json()
    names = {f["properties"]["name"] for f in europe["features"]}
    assert {"Germany", "Austria", "Switzerland", "Czechia"} <= names and "Brazil" not in names
    assert "numberMatched" not in europe


def test_crs_and_bbox_crs(server):
    url = server.ogc + "/collections/buildings/items"
    plain = httpx.get(url, params={"limit": 5}).json()["features"]
    # /conf/crs/crs-parameter: EPSG:4326 in its own axis order, lat before lon.
    r = httpx.get(url, params={"limit": 5, "crs": EPSG_4326})
    assert r.headers["content-crs"] == f"<{EPSG_4326}>"
    for a, b in zip(plain, r.json()["features"], strict=True):
        xy = np.asarray(a["geometry"]["coordinates"][0])
        assert np.array_equal(xy[:, ::-1], np.asarray(b["geometry"]["coordinates"][0]))
    # EPSG:3857 as pyproj gives it.
    m = httpx.get(url, params={"limit": 5, "crs": EPSG_3857}).json()["features"]
    to = Transformer.from_crs("OGC:CRS84", "EPSG:3857", always_xy=True)
    for a, b in zip(plain, m, strict=True):
        xy = np.asarray(a["geometry"]["coordinates"][0])
        x, y = to.transform(xy[:, 0], xy[:, 1])
        assert np.allclose(np.column_stack([x, y]), b["geometry"]["coordinates"][0], rtol=0, atol=1e-6)
    # /conf/crs/bbox-crs-parameter: one box, in three CRSs, selects the same features.
    lon0, lat0, lon1, lat1 = 14.395, 50.100, 14.405, 50.106
    x0, y0 = to.transform(lon0, lat0)
    x1, y1 = to.transform(lon1, lat1)
    got = []
    for bbox, crs in (
        (f"{lon0},{lat0},{lon1},{lat1}", CRS84),
        (f"{lat0},{lon0},{lat1},{lon1}", EPSG_4326),
        (f"{x0},{y0},{x1},{y1}", EPSG_3857),
    ):
        doc = httpx.get(url, params={"bbox": bbox, "bbox-crs": crs, "limit": 1000}).json()
        got.append([f["id"] for f in doc["features"]])
    assert got[0] and got[0] == got[1] == got[2]


def test_one_item(server):
    url = server.ogc + "/collections/countries/items"
    first = httpx.get(url, params={"limit": 3}).json()["features"][2]
    # /conf/core/f-op, /conf/core/f-success: the same feature, with its links.
    r = httpx.get(f"{url}/2")
    assert r.status_code == 200 and r.headers["content-type"] == "application/geo+json"
    doc = r.json()
    assert (
        doc["id"] == 2 and doc["properties"] == first["properties"] and doc["geometry"] == first["geometry"]
    )
    assert {lk["rel"] for lk in doc["links"]} == {"self", "collection"}
    for missing in ("177", "-1", "abc", "99999999999999999999"):
        assert httpx.get(f"{url}/{missing}").status_code == 404, missing


# -- real clients --


def test_gdal_oapif_reads_exactly_the_stored_features(server):
    # GDAL's OAPIF driver, in the pyogrio wheel, as QGIS reads the service.
    names = {n for n, _ in pyogrio.list_layers(f"OAPIF:{server.ogc}")}
    assert {"countries", "buildings"} <= names
    stored = _stored(server.base, "buildings")
    # A small page size, so the driver follows next links through the whole layer.
    _, fids, wkb, fields = pyogrio.raw.read(
        f"OAPIF:{server.ogc}", layer="buildings", PAGE_SIZE=25, return_fids=True
    )
    assert len(wkb) == len(stored) == 144
    # The features' ids are the ones they were stored with (strings, so GDAL gives them as its
    # field ``id`` and numbers its FIDs itself), and their properties its other fields.
    assert list(fields[0]) == [f["id"] for f in stored] == [f"b{i}" for i in range(144)]
    assert list(fields[1]) == [f["properties"]["n"] for f in stored] and len(set(fids)) == 144
    got = shapely.from_wkb(wkb)
    want = [shapely.geometry.shape(f["geometry"]) for f in stored]
    assert all(shapely.equals_exact(a, b, 0) for a, b in zip(got, want, strict=True))
    # With a bbox, GDAL gives the stored features whose shapes meet it.
    box = (14.395, 50.100, 14.405, 50.106)
    _, _, wkb, _ = pyogrio.raw.read(f"OAPIF:{server.ogc}", layer="buildings", bbox=box, PAGE_SIZE=10)
    inside = [w for w in want if w.intersects(shapely.box(*box))]
    assert 0 < len(wkb) == len(inside)
    assert sorted(shapely.from_wkb(wkb), key=lambda g: g.wkb) == sorted(inside, key=lambda g: g.wkb)


def test_owslib_features_client(server):
    from owslib.ogcapi.features import Features

    api = Features(server.ogc)
    assert "http://www.opengis.net/spec/ogcapi-features-1/1.0/conf/core" in api.conformance()["conformsTo"]
    assert {c["id"] for c in api.collections()["collections"]} >= {"countries", "buildings"}
    assert api.collection("countries")["itemType"] == "feature"
    items = api.collection_items("countries", limit=5, bbox=[5, 45, 15, 55])
    assert items["numberReturned"] == len(items["features"]) == 5
    one = api.collection_item("countries", "4")
    assert one["id"] == 4 and one["type"] == "Feature"
    assert math.isclose(
        shapely.geometry.shape(one["geometry"]).area,
        shapely.geometry.shape(_stored(server.base, "countries")[4]["geometry"]).area,
    )


def test_next_links_keep_the_query_and_the_version(server):
    doc = httpx.get(
        server.ogc + "/collections/countries/items",
        params={"limit": 10, "crs": EPSG_4326, "bbox": "-20,-40,60,40"},
    ).json()
    (nxt,) = [lk["href"] for lk in doc["links"] if lk["rel"] == "next"]
    q = parse_qs(urlsplit(nxt).query)
    assert q["crs"] == [EPSG_4326] and q["bbox"] == ["-20,-40,60,40"] and q["limit"] == ["10"]
    assert q["version"] == [httpx.get(server.base + "/v1/layers/countries").json()["version"]]


def test_a_version_that_is_no_hash_names_no_file(server):
    # A next link's version reaches the store only as the 16 hex digits of a hash.
    for version in ("../../etc/passwd", "0123456789abcdeg", "x" * 200):
        for url in (
            f"{server.ogc}/collections/countries/items",
            f"{server.base}/v1/layers/countries/features",
        ):
            r = httpx.get(url, params={"after": 3, "version": version})
            assert r.status_code in (409, 422), (url, version, r.status_code)
    assert httpx.get(f"{server.ogc}/collections/countries/items/\u0663").status_code == 404


def test_a_bbox_with_its_axes_swapped_is_remarked_on(server):
    """Bubeneč lies at lon 14.40, lat 50.10: a box sent latitude first misses it, and says why."""
    lon0, lat0, lon1, lat1 = 14.395, 50.100, 14.405, 50.106
    items = server.ogc + "/collections/buildings/items"
    right = httpx.get(items, params={"bbox": f"{lon0},{lat0},{lon1},{lat1}"}).json()
    assert right["features"] and "warnings" not in right
    for bbox, crs, order in (
        (f"{lat0},{lon0},{lat1},{lon1}", CRS84, "minlon,minlat,maxlon,maxlat with bbox-crs CRS84"),
        (f"{lon0},{lat0},{lon1},{lat1}", EPSG_4326, "minlat,minlon,maxlat,maxlon with bbox-crs EPSG:4326"),
    ):
        doc = httpx.get(items, params={"bbox": bbox, "bbox-crs": crs}).json()
        (warning,) = doc["warnings"]
        assert doc["features"] == [] and "bbox meets none of layer 'buildings'" in warning
        assert "with its axes swapped it would" in warning and order in warning
    v1 = httpx.get(
        f"{server.base}/v1/layers/buildings/features", params={"bbox": f"{lat0},{lon0},{lat1},{lon1}"}
    )
    (warning,) = v1.json()["warnings"]
    assert "minlon,minlat,maxlon,maxlat in WGS 84 degrees" in warning
    # A box that misses for no such reason is not remarked on.
    far = httpx.get(items, params={"bbox": "100,10,101,11"}).json()
    assert far["features"] == [] and "warnings" not in far


def _ids(url: str, params: dict) -> list[int]:
    """Every feature id a query gives, following its next links."""
    out, doc = [], httpx.get(url, params=params).json()
    while True:
        out += [f["id"] for f in doc["features"]]
        nxt = [lk["href"] for lk in doc["links"] if lk["rel"] == "next"]
        if not nxt:
            return out
        doc = httpx.get(nxt[0]).json()


def test_a_bbox_across_the_antimeridian(server):
    """/req/core/fc-bbox-definition: a west edge east of the east edge spans 180°.  Fiji and
    Russia lie either side of it in Natural Earth's countries."""
    items = server.ogc + "/collections/countries/items"
    across = _ids(items, {"bbox": "177,-20,-178,70", "limit": 2})
    west = _ids(items, {"bbox": "177,-20,180,70", "limit": 1000})
    east = _ids(items, {"bbox": "-180,-20,-178,70", "limit": 1000})
    assert across == sorted(set(west) | set(east)) and len(across) >= 2
    names = {
        f["properties"]["name"]
        for f in httpx.get(items, params={"bbox": "177,-20,-178,70", "limit": 50}).json()["features"]
    }
    assert {"Fiji", "Russia"} <= names
    # The same box in EPSG:4326's order, latitude first.
    assert _ids(items, {"bbox": "-20,177,70,-178", "bbox-crs": EPSG_4326, "limit": 3}) == across


def test_a_page_of_a_document_escapes_what_a_client_stored():
    """The HTML of an OGC answer comes from a template, autoescaped: a layer's title, a feature's
    id or properties are text on the page, never markup."""
    from service.web.routes._ogc import MAX_COLUMNS, page

    doc = {
        "title": "<script>alert(1)</script>",
        "description": "bike & walk",
        "links": [{"href": '/x?a=1&b="2"', "rel": "self", "type": "application/json"}],
        "collections": [{"id": "c<1>", "links": [{"rel": "self", "href": "/ogc/collections/c1"}]}],
        "features": [
            {
                "type": "Feature",
                "id": "<i>7</i>",
                "geometry": {"type": "Point", "coordinates": [1, 2]},
                "properties": {f"p{k}": f"<v{k}>" for k in range(MAX_COLUMNS + 3)},
            }
        ],
    }
    text = page("A <title>", doc)
    assert "<script" not in text and "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert "<title>A &lt;title&gt;</title>" in text
    assert "<p>bike &amp; walk</p>" in text
    assert 'href="/x?a=1&amp;b=&#34;2&#34;"' in text
    assert '<a href="/ogc/collections/c1">c&lt;1&gt;</a>' in text
    head = text[text.index("<tr>") : text.index("</tr>")]
    assert head.count("<th>") == 2 + MAX_COLUMNS  # id, geometry and the first properties
    assert "<td>&lt;i&gt;7&lt;/i&gt;</td><td>Point</td><td>&lt;v0&gt;</td>" in text
    assert "<i>" not in text
