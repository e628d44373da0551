"""``ston layer`` over real files of the formats GIS tools write, and against a
real service on loopback with two worker processes."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import numpy as np
import orjson
import pyogrio.raw
import pytest
import shapely
from pyproj import Transformer

from service.cli import main

from ..service import _server
from ._city import feature_collection, houses

ROUTE = {
    "type": "LineString",
    "coordinates": [
        [13.3999, 52.50052],
        [13.4015, 52.50058],
        [13.4031, 52.50052],
        [13.4031, 52.50038],
        [13.4015, 52.50032],
    ],
}
OSM = """<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6" generator="ston tests">
  <node id="1" lat="52.5000" lon="13.4000"/><node id="2" lat="52.5000" lon="13.4001"/>
  <node id="3" lat="52.5001" lon="13.4001"/><node id="4" lat="52.5001" lon="13.4000"/>
  <node id="5" lat="52.5000" lon="13.4002"/><node id="6" lat="52.5000" lon="13.4003"/>
  <node id="7" lat="52.5001" lon="13.4003"/><node id="8" lat="52.5001" lon="13.4002"/>
  <way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/><nd ref="1"/><tag k="building" v="yes"/></way>
  <way id="11"><nd ref="5"/><nd ref="6"/><nd ref="7"/><nd ref="8"/><nd ref="5"/><tag k="building" v="house"/></way>
</osm>
"""


def _write(path, driver, crs="EPSG:4326"):
    p = houses(30)
    g = p.geoms
    if crs != "EPSG:4326":
        t = Transformer.from_crs(4326, crs, always_xy=True)
        g = shapely.transform(g, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1])))
    ids = np.array(p.ids, dtype=object)
    levels = np.arange(len(g)) % 5
    pyogrio.raw.write(
        path,
        np.array(shapely.to_wkb(g), dtype=object),
        [ids, levels],
        ["id", "levels"],
        driver=driver,
        crs=crs,
        geometry_type="Polygon",
        # A GeoJSON feature's id is its id member (RFC 7946), which GDAL writes from this field.
        layer_options={"ID_FIELD": "id"} if driver == "GeoJSON" else {},
    )
    return p


@pytest.mark.parametrize(
    ("file", "driver", "crs"),
    [
        ("city.gpkg", "GPKG", "EPSG:4326"),
        ("city.shp", "ESRI Shapefile", "EPSG:25833"),
        ("city.fgb", "FlatGeobuf", "EPSG:3857"),
        ("city.geojson", "GeoJSON", "EPSG:4326"),
    ],
)
def test_import_any_format_then_tighten_against_it(tmp_path, capsys, file, driver, crs):
    src = tmp_path / file
    p = _write(src, driver, crs)
    data = str(tmp_path / "data")
    assert main(["layer", "import", "city", str(src), "--data-dir", data, "-q"]) == 0
    meta = json.loads(capsys.readouterr().out)
    assert meta["features"] == 900 and meta["geometry_types"] == {"Polygon": 900}
    assert meta["bbox"] == pytest.approx([13.4, 52.5, 13.403, 52.5059], abs=1e-7)
    # Attributes are kept as properties; the id field is the feature id.
    layers = __import__("service.layers", fromlist=["x"]).open_layers(data, None)
    rows = layers.store.rows(layers.current("city"), (13.4, 52.5, 13.40005, 52.50005), props=True)
    assert orjson.loads(rows.ids[0]) == "h0" and orjson.loads(rows.props[0]) == {"levels": 0}
    route = tmp_path / "route.geojson"
    route.write_text(json.dumps(ROUTE))
    out = tmp_path / "out.geojson"
    assert main(["tighten", str(route), "--layer", "city", "--data-dir", data, "-o", str(out), "-q"]) == 0
    by_layer = json.loads(out.read_text())["properties"]
    obstacles = tmp_path / "obstacles.geojson"
    obstacles.write_text(json.dumps(feature_collection(p)))
    assert main(["tighten", str(route), str(obstacles), "-o", str(out), "-q"]) == 0
    inline = json.loads(out.read_text())["properties"]
    assert by_layer["length_m"] == pytest.approx(inline["length_m"], rel=1e-8)
    assert by_layer["diagnostics"]["layers"][0]["name"] == "city"


def test_osm_multipolygons_ls_and_rm(tmp_path, capsys):
    src = tmp_path / "district.osm"
    src.write_text(OSM)
    data = str(tmp_path / "data")
    assert (
        main(
            ["layer", "import", "osm", str(src), "--source-layer", "multipolygons", "--data-dir", data, "-q"]
        )
        == 0
    )
    meta = json.loads(capsys.readouterr().out)
    assert meta["features"] == 2 and meta["geometry_types"] == {"MultiPolygon": 2}
    assert main(["layer", "ls", "--data-dir", data]) == 0
    assert capsys.readouterr().out.startswith("osm\t" + meta["version"])
    assert main(["layer", "rm", "osm", "--data-dir", data]) == 0
    assert main(["layer", "rm", "osm", "--data-dir", data]) == 2
    assert "no layer named 'osm'" in capsys.readouterr().err


def test_import_errors_are_one_line(tmp_path, capsys):
    data = str(tmp_path / "data")
    assert main(["layer", "import", "Bad", "x.gpkg", "--data-dir", data]) == 2
    assert "must match" in capsys.readouterr().err
    assert main(["layer", "import", "ok", str(tmp_path / "missing.gpkg"), "--data-dir", data]) == 2
    assert "missing.gpkg" in capsys.readouterr().err
    nocrs = tmp_path / "nocrs.geojsonseq"
    nocrs.write_text(
        '{"type":"Feature","properties":{},"geometry":{"type":"Point","coordinates":[1e7,1e7]}}\n'
    )
    assert main(["layer", "import", "ok", str(nocrs), "--data-dir", data, "--crs", "EPSG:4326"]) == 2
    assert "not a WGS 84 longitude and latitude" in capsys.readouterr().err
    assert main(["tighten", "route.geojson", "--data-dir", data]) == 2
    assert "OBSTACLES file or --layer" in capsys.readouterr().err


def test_import_into_postgis(tmp_path, capsys, postgres):
    src = tmp_path / "city.gpkg"
    _write(src, "GPKG")
    assert main(["layer", "import", "pgcity", str(src), "--database-url", postgres.url, "-q"]) == 0
    meta = json.loads(capsys.readouterr().out)
    assert meta["store"] == "postgis" and meta["features"] == 900
    assert main(["layer", "rm", "pgcity", "--database-url", postgres.url]) == 0


def test_against_a_server_with_two_workers(tmp_path, capsys):
    """A real service (uvicorn, two worker processes, one data dir): a layer
    imported through it is served by both workers, and after a replace has
    answered no worker serves the old version."""
    src = tmp_path / "city.gpkg"
    _write(src, "GPKG")
    env = {"STON_DATA_DIR": str(tmp_path / "data"), "STON_ADMIN_TOKEN": "tok", "STON_WORKERS": "2"}
    srv = _server.start(env)
    try:
        base = ["--server", srv.base, "--token", "tok"]
        assert main(["layer", "import", "city", str(src), *base, "-q"]) == 0
        v1 = json.loads(capsys.readouterr().out)["version"]
        body = {"route": ROUTE, "obstacles": {"layer": "city"}}
        with httpx.Client(base_url=srv.base, timeout=30) as c:
            seen = {
                c.post("/v1/tighten", json=body).json()["properties"]["diagnostics"]["layers"][0]["version"]
                for _ in range(12)
            }
            assert seen == {v1}
            fewer = houses(30)
            keep = np.nonzero(np.arange(len(fewer)) % 3 != 0)[0]
            sub = type(fewer)(fewer.geoms[keep], [fewer.ids[k] for k in keep], [fewer.props[k] for k in keep])
            r = c.put(
                "/v1/layers/city", json=feature_collection(sub), headers={"Authorization": "Bearer tok"}
            )
            assert r.status_code == 200
            v2 = r.json()["version"]
            # New connections each time, so both workers answer.
            for _ in range(12):
                got = httpx.post(srv.base + "/v1/tighten", json=body, timeout=30).json()
                assert got["properties"]["diagnostics"]["layers"][0]["version"] == v2
        assert main(["layer", "ls", "--server", srv.base]) == 0
        assert capsys.readouterr().out.startswith("city\t" + v2)
        # ston tighten solves on the server as well, against the server's layer, as the API answers.
        route, out = tmp_path / "route.geojson", tmp_path / "out.geojson"
        route.write_text(json.dumps(ROUTE))
        assert (
            main(["tighten", str(route), "--layer", "city", "--server", srv.base, "-o", str(out), "-q"]) == 0
        )
        answer = json.loads(out.read_text())
        direct = httpx.post(srv.base + "/v1/tighten", json=body, timeout=30).json()
        assert answer["geometry"] == direct["geometry"]
        assert answer["properties"]["diagnostics"]["layers"][0]["version"] == v2
        assert main(["layer", "rm", "city", "--server", srv.base]) == 2  # no token
        assert main(["layer", "rm", "city", *base]) == 0
        capsys.readouterr()
        assert main(["layer", "ls", "--server", srv.base]) == 0
        listed = capsys.readouterr()
        assert listed.out == "" and listed.err == f"no layers are stored in {srv.base}\n"
        # A layer the server does not have: the message names the command that stores one.
        assert main(["tighten", str(route), "--layer", "city", "--server", srv.base, "-q"]) == 2
        err = capsys.readouterr().err
        assert "422 /obstacles/layer: no layer named 'city'" in err and "`ston layer import city FILE`" in err
    finally:
        log = srv.stop()
    assert "Traceback" not in log, log


def test_a_real_openstreetmap_extract(tmp_path, capsys):
    """The multipolygons of a real .osm.pbf (examples/osm-finland): its broken
    rings are mended or dropped and reported, never a failed import."""
    pbf = Path(__file__).resolve().parents[2] / "examples" / "osm-finland" / "town.osm.pbf"
    data = str(tmp_path / "data")
    args = [
        "layer",
        "import",
        "town",
        str(pbf),
        "--source-layer",
        "multipolygons",
        "--where",
        "building IS NOT NULL",
    ]
    assert main([*args, "--data-dir", data, "-q"]) == 0
    meta = json.loads(capsys.readouterr().out)
    assert meta["features"] > 2000 and "MultiPolygon" in meta["geometry_types"]
    assert meta["bbox"][0] > 26.9 and meta["bbox"][3] < 60.6
    # OpenStreetMap's licence asks for its credit wherever the data is shown: kept with the layer.
    assert meta["attribution"] == "© OpenStreetMap contributors, ODbL 1.0"
    assert sum(meta["repairs"].get(k, 0) for k in ("made_valid", "unreadable_dropped")) >= 1
    route = tmp_path / "route.geojson"
    route.write_text((pbf.parent / "route.geojson").read_text())
    out = tmp_path / "out.geojson"
    assert main(["tighten", str(route), "--layer", "town", "--data-dir", data, "-o", str(out), "-q"]) == 0
    props = json.loads(out.read_text())["properties"]
    assert props["length_m"] < props["input_length_m"] and props["diagnostics"]["stop_reason"] == "converged"


def test_a_filter_the_file_cannot_take_is_one_line_and_status_2(tmp_path, capsys):
    """A --where naming a field the file's layer lacks (an extract's points have no
    ``building``) is the file's mistake, said in one line: never a traceback."""
    pbf = Path(__file__).resolve().parents[2] / "examples" / "osm-finland" / "town.osm.pbf"
    args = [
        "layer",
        "import",
        "town",
        str(pbf),
        "--source-layer",
        "points",
        "--where",
        "building IS NOT NULL",
    ]
    assert main([*args, "-q", "--data-dir", str(tmp_path / "data")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "cannot be filtered by 'building IS NOT NULL'" in err and "town.osm.pbf (layer points)" in err
    # Nothing was stored.
    assert main(["layer", "ls", "--data-dir", str(tmp_path / "data")]) == 0
    assert "town" not in capsys.readouterr().out


def test_a_file_of_several_layers_is_read_from_the_one_that_holds_obstacles_or_refused(tmp_path, capsys):
    """An OpenStreetMap extract with no --source-layer is read from its multipolygons, whose
    buildings are obstacles, not from GDAL's first layer (its points).  Any other file of
    several layers is refused, naming them."""
    pbf = Path(__file__).resolve().parents[2] / "examples" / "osm-finland" / "town.osm.pbf"
    data = str(tmp_path / "data")
    assert (
        main(
            ["layer", "import", "town", str(pbf), "--where", "building IS NOT NULL", "-q", "--data-dir", data]
        )
        == 0
    )
    meta = json.loads(capsys.readouterr().out)
    assert "MultiPolygon" in meta["geometry_types"] and "Point" not in meta["geometry_types"]
    assert meta["features"] > 2000
    two = tmp_path / "two.gpkg"
    for name in ("roads", "houses"):
        pyogrio.raw.write(
            str(two),
            geometry=np.array([shapely.to_wkb(shapely.Point(13.4, 52.5))], dtype=object),
            field_data=[],
            fields=[],
            layer=name,
            driver="GPKG",
            geometry_type="Point",
            crs="EPSG:4326",
            append=two.exists(),
        )
    assert main(["layer", "import", "two", str(two), "-q", "--data-dir", data]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "2 layers (roads, houses)" in err and "--source-layer" in err
    assert (
        main(["layer", "import", "two", str(two), "--source-layer", "houses", "-q", "--data-dir", data]) == 0
    )
    assert json.loads(capsys.readouterr().out)["features"] == 1


@pytest.mark.parametrize("with_ids", [True, False])
def test_put_and_import_of_one_geojson_file_give_the_same_ids_everywhere(tmp_path, capsys, with_ids):
    """One id per feature: the GeoJSON ``id`` member when the file has one (its ``id``
    property is a property), else the row, the same through PUT and ``ston layer import``,
    in /v1/layers, in OGC items (looked up by it) and in the errors that name a feature."""
    doc = json.loads(
        (Path(__file__).resolve().parents[2] / "examples" / "buildings" / "obstacles.geojson").read_text()
    )
    for k, f in enumerate(doc["features"]):  # each has an ``id`` property, "B00", ...
        if with_ids:
            f["id"] = 100 + k
    src = tmp_path / "b.geojson"
    src.write_text(json.dumps(doc))
    data = tmp_path / "data"
    assert main(["layer", "import", "cli", str(src), "--data-dir", str(data), "-q"]) == 0
    capsys.readouterr()
    srv = _server.start({"STON_ADMIN_TOKEN": "t", "STON_DATA_DIR": str(data)})
    try:
        r = httpx.put(
            f"{srv.base}/v1/layers/put",
            content=src.read_bytes(),
            headers={"Authorization": "Bearer t", "Content-Type": "application/geo+json"},
            timeout=60,
        )
        assert r.status_code == 201, r.text
        seen = {}
        for name in ("cli", "put"):
            v1 = httpx.get(f"{srv.base}/v1/layers/{name}/features?limit=100").json()["features"]
            ogc = httpx.get(f"{srv.base}/ogc/collections/{name}/items?limit=100").json()["features"]
            assert [f["id"] for f in v1] == [f["id"] for f in ogc]
            assert [f["properties"]["id"] for f in v1] == [f["properties"]["id"] for f in doc["features"]]
            seen[name] = [f["id"] for f in v1]
            # An item is found by that id, and is that feature.
            third = v1[3]
            item = httpx.get(f"{srv.base}/ogc/collections/{name}/items/{third['id']}").json()
            assert item["id"] == third["id"] and item["properties"] == third["properties"]
            # An error names the feature by the same id.
            inside = shapely.geometry.shape(third["geometry"]).representative_point()
            body = {
                "route": {"type": "LineString", "coordinates": [[inside.x, inside.y], [13.40, 52.52]]},
                "obstacles": {"layer": name},
            }
            detail = httpx.post(f"{srv.base}/v1/tighten", json=body, timeout=60).json()["detail"]
            assert f"inside feature {third['id']!r} of layer {name!r}".replace("'", "") in detail.replace(
                "'", ""
            )
        assert (
            seen["cli"]
            == seen["put"]
            == (
                [100 + k for k in range(len(doc["features"]))]
                if with_ids
                else list(range(len(doc["features"])))
            )
        )
    finally:
        log = srv.stop()
    assert "Traceback" not in log
