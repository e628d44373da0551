"""The ``ston`` console script on the example files."""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EX = Path(__file__).resolve().parents[2] / "examples"


def ston(*args, stdin=None):
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *args],
        capture_output=True,
        text=True,
        input=stdin,
        timeout=120,
    )


def test_tighten_an_example_to_a_file(tmp_path):
    out = tmp_path / "out.geojson"
    r = ston(
        "tighten", str(EX / "winding/route.geojson"), str(EX / "winding/obstacles.geojson"), "-o", str(out)
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["geometry"]["type"] == "LineString"
    assert doc["properties"]["length_m"] < doc["properties"]["input_length_m"]
    assert "sweeps" in r.stderr and "\x1b[" not in r.stderr  # a summary line; no progress bar off a terminal


def test_the_summary_names_the_crs_in_full(tmp_path):
    out = tmp_path / "out.geojson"
    r = ston(
        "tighten",
        str(EX / "buildings/route.geojson"),
        str(EX / "buildings/obstacles.geojson"),
        "-o",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    (line,) = r.stderr.strip().splitlines()
    working = json.loads(out.read_text())["properties"]["diagnostics"]["working_crs"]
    assert "EPSG:4326 (WGS 84)" in line and line.endswith(f"solved in {working}") and "+no_defs" in line
    assert " m on the ground, " in line and " bends; " in line


def test_degrees_sent_as_metres_are_warned_about(tmp_path):
    r = ston(
        "tighten",
        str(EX / "buildings/route.geojson"),
        str(EX / "buildings/obstacles.geojson"),
        "--crs",
        "EPSG:3857",
        "-o",
        str(tmp_path / "out.geojson"),
    )
    assert r.returncode == 0, r.stderr
    warning, summary = r.stderr.strip().splitlines()
    assert warning.startswith("ston: warning: every route coordinate is within ±180 and ±90")
    assert 'send "crs": "EPSG:4326"' in warning and "EPSG:3857 (WGS 84 / Pseudo-Mercator)" in summary


def test_swapped_axes_are_warned_about():
    route = json.loads((EX / "buildings/route.geojson").read_text())
    g = route["geometry"]
    g["coordinates"] = [[y, x] for x, y in g["coordinates"]]
    r = ston("tighten", "-", str(EX / "buildings/obstacles.geojson"), stdin=json.dumps(route))
    assert r.returncode == 0, r.stderr
    (warning,) = r.stderr.strip().splitlines()
    assert "none of the obstacles of /obstacles is near the route" in warning
    assert "swapped the route would lie among them" in warning


def test_a_second_route_is_told_to_ston_batch():
    route = json.loads((EX / "buildings/route.geojson").read_text())
    two = {"type": "FeatureCollection", "features": [route, route]}
    r = ston("tighten", "-", str(EX / "buildings/obstacles.geojson"), stdin=json.dumps(two))
    assert r.returncode == 2
    assert "a routes file to `ston batch tighten|smooth`" in r.stderr and "/v1/" not in r.stderr


def test_layer_ls_of_an_empty_store_says_so(tmp_path):
    r = ston("layer", "ls", "--data-dir", str(tmp_path / "empty"))
    assert r.returncode == 0 and r.stdout == ""
    assert r.stderr == f"no layers are stored in {tmp_path / 'empty'}\n"


def test_hull_to_stdout():
    r = ston("hull", str(EX / "hull/points.geojson"), "-q")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["geometry"]["type"] == "Polygon" and r.stderr == ""


@pytest.mark.parametrize(
    ("args", "stdin", "message"),
    [
        (
            ["tighten", "/no/such.geojson", str(EX / "winding/obstacles.geojson")],
            None,
            "cannot read route file",
        ),
        (["tighten", "-", str(EX / "winding/obstacles.geojson")], "{not json", "is not valid JSON"),
        (
            ["tighten", "-", str(EX / "winding/obstacles.geojson")],
            '{"type": "LineString", "coordinates": [[0, 0]]}',
            "at least 2 route points",
        ),
        (
            ["hull", "-"],
            '{"type": "MultiPoint", "coordinates": [[0, NaN]]}',
            "NaN is not a valid JSON number",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, stdin, message):
    r = ston(*args, stdin=stdin)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ston: error:") and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_help_lists_every_command():
    r = ston("--help")
    assert r.returncode == 0
    for cmd in ("tighten", "smooth", "hull", "plot", "serve"):
        assert cmd in r.stdout
    sub = ston("smooth", "--help")
    assert "--clearance-m" in sub.stdout and "--deadline-ms" in sub.stdout


def test_plot_writes_a_png(tmp_path):
    png = tmp_path / "fig.png"
    r = ston(
        "plot",
        "tighten",
        str(EX / "buildings/route.geojson"),
        str(EX / "buildings/obstacles.geojson"),
        "-o",
        str(png),
        "-q",
    )
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_version_and_plot_without_matplotlib_say_what_to_install(monkeypatch, capsys):
    from importlib.metadata import version

    from service.cli import commands

    assert ston("--version").stdout.strip() == f"ston {version('ston-route')}"
    # As after `make serve`: the runtime install has no matplotlib.
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert commands.main(["plot", "hull", str(EX / "hull/points.geojson"), "-o", "x.png"]) == 2
    err = capsys.readouterr().err
    assert err == "ston: error: ston plot needs matplotlib: pip install 'ston-route[cli]'\n"


def test_a_solver_failure_exits_70_with_one_line(monkeypatch, capsys, tmp_path):
    from service.cli import commands
    from ston_core import reference
    from ston_core.errors import ReferenceFailure

    def lost(*_a, **_k):
        raise ReferenceFailure("walk did not terminate")

    monkeypatch.setattr(reference.Reference, "shortest", lost)
    out = tmp_path / "out.geojson"
    assert (
        commands.main(
            [
                "tighten",
                "--verify",
                str(EX / "winding/route.geojson"),
                str(EX / "winding/obstacles.geojson"),
                "-o",
                str(out),
            ]
        )
        == commands.EXIT_SOFTWARE
    )
    err = capsys.readouterr().err
    assert err.startswith(
        "ston: error: the solver failed on this input (ReferenceFailure: walk did not terminate)"
    )
    assert err.count("\n") == 1 and not out.exists()


def test_serve_and_python_m_service_share_one_launcher():
    from service.cli import commands
    from service.settings import cores, serve_arguments

    serve = commands._parser().parse_args(["serve"])
    ap = argparse.ArgumentParser()
    serve_arguments(ap)
    module = ap.parse_args([])
    # Workers default to one per core this process may use.
    assert (
        (serve.host, serve.port, serve.workers)
        == (module.host, module.port, module.workers)
        == ("127.0.0.1", 8000, cores())
    )


def test_the_cli_does_not_load_the_web_stack(tmp_path):
    code = (
        "import sys; from service.cli import commands; "
        f"commands.main(['tighten', {str(EX / 'winding/route.geojson')!r}, {str(EX / 'winding/obstacles.geojson')!r}, "
        f"'-o', {str(tmp_path / 'o.geojson')!r}, '-q']); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('fastapi', 'uvicorn')))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_plot_smooth_draws_its_clearance_and_the_paper_schedule(tmp_path):
    png = tmp_path / "smooth.png"
    r = ston(
        "plot", "smooth", str(EX / "scattered/route.geojson"), str(EX / "scattered/obstacles.geojson"),
        "-o", str(png), "--clearance-m", "3", "-q",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 20_000
    r = ston(
        "plot", "tighten", str(EX / "winding/route.geojson"), str(EX / "winding/obstacles.geojson"),
        "-o", str(tmp_path / "w.png"), "--schedule", "paper", "-q",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr


def test_the_clearance_band_is_measured_on_the_ground():
    """A band 3 m wide either side of a lon/lat line at 60 N: its edge lies 3 m
    from the line on the ground, not 3 m of a degree-stretched map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import shapely
    from pyproj import CRS, Transformer

    from service.cli.plot import _clearance_band

    line = np.array([[10.0, 60.0], [10.002, 60.0005], [10.004, 60.0]])
    fig, ax = plt.subplots()
    _clearance_band(ax, [line], 3.0, CRS.from_epsg(4326))
    (patch,) = ax.patches
    to_m = Transformer.from_crs(4326, "+proj=aeqd +lat_0=60 +lon_0=10.002 +ellps=WGS84", always_xy=True)
    edge = np.column_stack(to_m.transform(*patch.get_xy().T))
    path = shapely.LineString(np.column_stack(to_m.transform(line[:, 0], line[:, 1])))
    d = shapely.distance(shapely.points(edge), path)
    assert d.min() > 2.9 and d.max() < 3.05, (d.min(), d.max())
    plt.close(fig)


def _in_3857(obj):
    """A GeoJSON object's coordinates in EPSG:3857, through pyproj."""
    from pyproj import Transformer

    to = Transformer.from_crs(4326, 3857, always_xy=True)
    if isinstance(obj, dict):
        return {k: (_xy(v, to) if k == "coordinates" else _in_3857(v)) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_in_3857(v) for v in obj]
    return obj


def _xy(c, to):
    if isinstance(c[0], (int, float)):
        return list(to.transform(c[0], c[1]))
    return [_xy(v, to) for v in c]


def test_a_plot_in_a_projected_crs_reads_as_a_map():
    """Whole sweeps on the colour bar, a scale bar of a round ground length, a clearance band that
    shows, and axes named as the CRS names them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pyproj import Geod, Transformer

    from service.cli import plot
    from service.pipeline import stages
    from service.settings import Settings

    route = _in_3857(json.loads((EX / "buildings/route.geojson").read_text()))
    obstacles = _in_3857(json.loads((EX / "buildings/obstacles.geojson").read_text()))
    doc = {
        "route": route,
        "obstacles": obstacles,
        "crs": "EPSG:3857",
        "options": {"clearance_m": 3, "snapshots": [1, 2], "max_sweeps": 2},
    }
    feature = stages.smooth(doc, stages.Call(Settings()))
    ax = plot.draw(feature, obstacles=obstacles, route=route, clearance_m=3)
    fig = ax.figure
    assert fig.axes[0] is ax
    bar = fig.axes[1]
    ticks = [float(t.get_text().replace("−", "-")) for t in bar.get_yticklabels() if t.get_text()]
    assert ticks and all(t == int(t) for t in ticks) and {1.0, 2.0} <= set(ticks), ticks
    assert ax.get_xlabel() == "easting (m), EPSG:3857" and ax.get_ylabel() == "northing (m), EPSG:3857"
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert len(labels) <= 6 and not any("e" in t for t in labels)  # plain numbers, few enough not to overlap
    # The scale bar: its drawn width is its label's length on the ground, at the map's middle.
    (bar_patch,) = [p for p in ax.patches if p.get_gid() == "scale bar"]
    (label,) = [t for t in ax.texts if t.get_gid() == "scale label"]
    metres = float(label.get_text().removesuffix(" m"))
    assert metres in (10, 20, 50, 100, 200, 500)
    x, y = bar_patch.get_x(), bar_patch.get_y()
    to = Transformer.from_crs(3857, 4326, always_xy=True)
    lon, lat = to.transform([x, x + bar_patch.get_width()], [y, y])
    assert abs(Geod(ellps="WGS84").inv(lon[0], lat[0], lon[1], lat[1])[2] / metres - 1) < 0.01
    # The 3 m band: filled and outlined, not a faint wash.
    bands = [p for p in ax.patches if p.get_gid() == "clearance"]
    assert bands and all(p.get_facecolor()[3] >= 0.3 and p.get_linewidth() > 0 for p in bands)
    plt.close(fig)


def test_ston_route_plans_the_shortest_path_and_alternatives(tmp_path):
    out = tmp_path / "routes.geojson"
    r = ston(
        "route", "13.3880,52.5160", "13.3930,52.5185", str(EX / "buildings/obstacles.geojson"),
        "--alternatives", "3", "-o", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    lengths = [f["properties"]["length_m"] for f in doc["features"]]
    assert len(lengths) == 3 and lengths == sorted(lengths) and doc["diagnostics"]["proven"] is True
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("3 paths: ") and "proven shortest" in line and "EPSG:4326 (WGS 84)" in line
    bad = ston("route", "13.3880", "13.3930,52.5185", str(EX / "buildings/obstacles.geojson"))
    assert bad.returncode == 2 and "FROM '13.3880' is not X,Y" in bad.stderr


def test_plot_draws_a_core_result_on_the_callers_axes():
    """As scipy's convex_hull_plot_2d: a result and an axes in, the same axes out, no file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import ston_core
    from service.cli import plot

    route = np.array([[0.0, 0.0], [1.0, 1.5], [2.0, 0.0]])
    obstacles = np.array([[1.0, 0.5], [0.9, 0.2]])
    res = ston_core.tighten(route, obstacles, snapshots=[0, 1])
    _, (left, right) = plt.subplots(1, 2)
    assert plot.draw(res, right, obstacles=obstacles, route=route, title="core") is right
    assert not left.lines  # the other axes untouched
    (final,) = [ln for ln in right.lines if ln.get_label() == "final path"]
    assert np.allclose(final.get_xydata(), res.path)
    assert right.get_title().startswith("core\n") and f"{res.sweeps} sweeps" in right.get_title()
    hull = ston_core.hull(np.random.default_rng(1).random((30, 2)))
    ax = plot.draw(hull)
    (ring,) = [ln for ln in ax.lines if ln.get_label() == "hull"]
    assert np.allclose(ring.get_xydata()[:-1], hull.vertices) and np.allclose(
        ring.get_xydata()[-1], hull.vertices[0]
    )
    plt.close("all")


def test_tighten_reads_what_gdal_reads_from_its_own_crs(tmp_path):
    """A route as a GPX track and the obstacles as a GeoPackage in Web Mercator (the way QGIS writes
    them) are tightened as the same GeoJSON files are: each taken from its own CRS into --crs,
    saying so.  A file of several layers is refused, naming them."""
    import pyogrio.raw
    import shapely
    from pyproj import Transformer

    route = json.loads((EX / "buildings/route.geojson").read_text())
    obstacles = json.loads((EX / "buildings/obstacles.geojson").read_text())
    line = shapely.geometry.shape(route["geometry"])
    track = tmp_path / "route.gpx"
    pyogrio.raw.write(
        str(track),
        np.array([shapely.to_wkb(shapely.MultiLineString([line]))], dtype=object),
        [],
        [],
        geometry_type="MultiLineString",
        crs="EPSG:4326",
        driver="GPX",
    )
    to = Transformer.from_crs(4326, 3857, always_xy=True).transform
    polys = [
        shapely.transform(shapely.geometry.shape(f["geometry"]), to, interleaved=False)
        for f in obstacles["features"]
    ]
    gpkg = tmp_path / "obstacles.gpkg"
    kinds = sorted({p.geom_type for p in polys})
    assert kinds == ["Polygon"]
    pyogrio.raw.write(
        str(gpkg),
        np.array(shapely.to_wkb(polys), dtype=object),
        [],
        [],
        geometry_type="Polygon",
        crs="EPSG:3857",
        driver="GPKG",
        layer="buildings",
    )
    want = ston("tighten", str(EX / "buildings/route.geojson"), str(EX / "buildings/obstacles.geojson"), "-q")
    got = ston("tighten", str(track), str(gpkg))
    assert want.returncode == 0 and got.returncode == 0, got.stderr
    a, b = json.loads(want.stdout)["properties"]["length_m"], json.loads(got.stdout)["properties"]["length_m"]
    assert b == pytest.approx(a, rel=1e-9)
    assert f"obstacles file {str(gpkg)!r} is in EPSG:3857: taken into EPSG:4326" in got.stderr
    pyogrio.raw.write(
        str(gpkg),
        np.array(shapely.to_wkb(polys[:3]), dtype=object),
        [],
        [],
        geometry_type="Polygon",
        crs="EPSG:3857",
        driver="GPKG",
        layer="more",
    )
    two = ston("tighten", str(track), str(gpkg))
    assert (
        two.returncode == 2
        and "has 2 layers (buildings, more)" in two.stderr
        and "Traceback" not in two.stderr
    )
