"""``ston batch``: a file of routes against one obstacle set, in and out through GDAL.

Routes and results go through pyogrio, so any format GDAL writes works: GPX
tracks and routes, GeoPackage, FlatGeobuf, GeoJSON, GeoJSONSeq, Shapefile.
Each result keeps the route's attributes and adds ``ston_index`` (its row
in the input), ``length_before_m``, ``length_m``, ``sweeps``,
``stop_reason`` and ``error`` (a file ston batch wrote has its own replaced,
so its answers can be sent back); a failed route keeps its own geometry, has
nulls where it has no answer, and goes to the error report as well.  The
output layer has the geometry type of the routes (LineString, or
MultiLineString when a route has several parts or crosses the
antimeridian), so every row fits its layer.  Results are written in input
order, in chunks where the format can append, so ``--resume`` after an
interruption skips the routes already written.

GPX tracks stay tracks.  Their points keep ``ele`` and ``time`` where the
answer keeps the track's own vertex; a vertex the answer adds (an
obstacle's corner) gets them interpolated at its nearest point along the
track, never earlier than the vertex before it.  GPX gives a track no
place for other values, so the results' fields ride on every track point
as GDAL extensions (``<ogr:length_m>``, ...); the track's own fields other
than its name are kept there too, as ``track_desc``, ``track_type``, ....
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from dataclasses import field as dc_field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pyogrio
import pyogrio.raw
import shapely
from pyproj import CRS

from .. import DISTRIBUTION
from ..errors import BadCRS
from ..geo.projection import parse_crs, shapes_from_lonlat, shapes_to_lonlat
from ..pipeline.fleet import Item, Spec, run_dask, run_local
from ..pipeline.imports import READ_ERRORS
from ..pipeline.options import SCHEDULES, SmoothOptions, TightenOptions, describe
from ..units import LONLAT_CRS
from ._words import for_cli
from .layer import store_arguments

CHUNK = 200  # results written per append
_APPENDS = {"GPKG", "ESRI Shapefile", "GeoJSONSeq", "SQLite", "CSV"}
# Formats that are WGS 84 lon/lat by definition: GPX always, GeoJSON by RFC 7946
# (unless --keep-crs asks for the routes' own CRS, in GDAL's legacy crs member).
_LONLAT_ALWAYS = {"GPX"}
_RFC7946 = {
    "GeoJSON": {"RFC7946": "YES", "COORDINATE_PRECISION": "15"},
    "GeoJSONSeq": {"COORDINATE_PRECISION": "15"},
}


def output_crs(driver: str, routes_crs: CRS, keep_crs: bool) -> CRS:
    """The CRS OUTPUT is written in: lon/lat where the format says so, else the routes'."""
    if driver in _LONLAT_ALWAYS or (driver in _RFC7946 and not keep_crs):
        return parse_crs(LONLAT_CRS)
    return routes_crs


_OUT_FIELDS = ["ston_index", "length_before_m", "length_m", "sweeps", "stop_reason", "error"]


class BatchCliError(Exception):
    pass


@dataclass
class Routes:
    """A routes file as read: features in lon/lat, its CRS and fields, and GPX tracks' points."""

    items: list[Item]
    crs: CRS
    fields: list[str]
    geometry_type: str  # of the output layer
    points: dict[int, Vertices] = dc_field(default_factory=dict)  # by ston_index, for GPX tracks


@dataclass
class Vertices:
    """A GPX track's vertices, in order, with their elevation and time (None where absent)."""

    xy: np.ndarray
    ele: list[float | None]
    time: list[str | None]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "batch",
        help="tighten, smooth or plan a file of routes",
        description="Tighten or smooth every route of ROUTES (GPX, GeoPackage, GeoJSON, FlatGeobuf, ...) "
        "against one obstacle set, or plan the shortest path between each one's first and last "
        "positions (route), writing OUTPUT in the format its name says.",
    )
    p.add_argument("mode", choices=["tighten", "smooth", "route"])
    p.add_argument("routes", metavar="ROUTES")
    p.add_argument("output", metavar="OUTPUT")
    p.add_argument(
        "--routes-layer", dest="routes_layer", help="the routes file's layer (GPX: tracks or routes)"
    )
    p.add_argument("--obstacles", help="an obstacles file GDAL reads")
    p.add_argument("--obstacles-layer", dest="obstacles_layer", help="its layer")
    p.add_argument("--layer", help="a stored obstacle layer instead (see `ston layer`)")
    store_arguments(p)
    p.add_argument("--server", help="take --layer from this STON service, e.g. http://localhost:8000")
    p.add_argument("--format", dest="driver", help="GDAL driver for OUTPUT (default: from its name)")
    p.add_argument(
        "--keep-crs",
        action="store_true",
        dest="keep_crs",
        help="GeoJSON OUTPUT in the routes' CRS (a legacy crs member) rather than RFC 7946 lon/lat; "
        "GPX is always lon/lat",
    )
    p.add_argument("--errors", help="the error report, CSV (default OUTPUT's name + .errors.csv)")
    p.add_argument("--resume", action="store_true", help="skip routes already in OUTPUT")
    p.add_argument("--workers", type=int, help="run on a Dask LocalCluster of this many processes")
    p.add_argument("--scheduler", help="run on an existing Dask cluster, e.g. tcp://scheduler:8786")
    p.add_argument("--schedule", choices=SCHEDULES, help=describe(TightenOptions, "schedule"))
    p.add_argument(
        "--clearance-m", type=float, dest="clearance_m", help=describe(SmoothOptions, "clearance_m")
    )
    p.add_argument(
        "--on-crossing",
        choices=["refuse", "detour"],
        dest="on_crossing",
        help="a route that crosses an obstacle: refused (its error row), or taken round it first",
    )
    p.add_argument("--max-sweeps", type=int, dest="max_sweeps")
    p.add_argument("--deadline-ms", type=int, dest="deadline_ms", help="per route")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def gpx_routes(path: str) -> str:
    """The layer of a GPX file that holds its routes: a GPS device writes tracks, a route planner
    routes; the tracks when there are any."""
    tracks = pyogrio.read_info(path, layer="tracks", force_feature_count=True)["features"]
    return "tracks" if tracks > 0 else "routes"


def _read_routes(path: str, layer: str | None, *, plans: bool = False) -> Routes:
    """``plans``: the routes are from/to pairs (their first and last positions), and a
    MultiPoint is read as the line through its points, so that every row fits one layer."""
    try:
        if layer is None and path.lower().endswith(".gpx"):
            layer = gpx_routes(path)
        info = pyogrio.read_info(path, layer=layer)
        _, fids, wkb, data = pyogrio.raw.read(path, layer=layer, force_2d=True, return_fids=True)
        tracks = _track_points(path, fids) if path.lower().endswith(".gpx") and layer == "tracks" else {}
    except READ_ERRORS as e:
        raise BatchCliError(f"cannot read routes {path!r}: {e}") from None
    try:
        crs = parse_crs(info.get("crs") or LONLAT_CRS)
    except BadCRS as e:
        raise BatchCliError(f"routes {path!r}: its CRS cannot be read: {e}") from None
    every = [str(f) for f in info["fields"]]
    # A file ston batch wrote, sent back: its results' columns (GPX extensions read as ogr_...)
    # are this run's to write again, not attributes to keep beside them.
    fields = [f for f in every if f.removeprefix("ogr_") not in _OUT_FIELDS]
    geoms = shapely.from_wkb(wkb)
    geoms = shapes_to_lonlat(geoms, crs)
    if plans:
        for i, g in enumerate(geoms):
            if g is not None and g.geom_type == "MultiPoint" and shapely.get_num_geometries(g) >= 2:
                geoms[i] = shapely.LineString(shapely.get_coordinates(g))
    columns = {f: list(data[k]) for k, f in enumerate(every)}
    items: list[Item] = []
    for i, g in enumerate(geoms):
        props = {f: _plain(columns[f][i]) for f in fields}
        geometry = orjson.loads(shapely.to_geojson(g)) if g is not None else None
        items.append((i, {"type": "Feature", "properties": props, "geometry": geometry}))
    multi = tracks or any(_parts(g) > 1 or _near_antimeridian(g) for g in geoms if g is not None)
    return Routes(items, crs, fields, "MultiLineString" if multi else "LineString", tracks)


def _parts(g: Any) -> int:
    return int(shapely.get_num_geometries(g)) if g.geom_type.startswith("Multi") else 1


def _near_antimeridian(g: Any) -> bool:
    """A route this close to ±180° may be answered cut in two there (RFC 7946, 3.1.9)."""
    return bool(np.abs(shapely.get_coordinates(g)[:, 0]).max(initial=0.0) > 179.0)


def _track_points(path: str, fids: np.ndarray) -> dict[int, Vertices]:
    """Each track's vertices with their ``ele`` and ``time``, keyed by the track's row."""
    _, _, wkb, data = pyogrio.raw.read(
        path,
        layer="track_points",
        columns=["track_fid", "track_seg_id", "track_seg_point_id", "ele", "time"],
        datetime_as_string=True,
    )
    xy = shapely.get_coordinates(shapely.from_wkb(wkb))
    track, seg, point, ele, when = data
    row = {int(f): k for k, f in enumerate(fids)}
    out: dict[int, Vertices] = {}
    order = np.lexsort((point, seg, track))
    for fid in np.unique(track):
        k = order[track[order] == fid]
        out[row[int(fid)]] = Vertices(
            xy[k], [None if v != v else float(v) for v in ele[k]], [_plain(v) for v in when[k]]
        )
    return out


def _instant(text: str | None) -> float | None:
    if text is None:
        return None
    t = datetime.fromisoformat(text)
    return (t if t.tzinfo else t.replace(tzinfo=UTC)).timestamp()


def _carried(track: Vertices, xy: np.ndarray) -> tuple[list[float | None], list[str | None]]:
    """``ele`` and ``time`` for the answer's vertices ``xy`` (lon/lat) along ``track``.

    A vertex at one of the track's own keeps its values as they were; any
    other is placed at its nearest point along the track (by degrees, which
    is exact enough to order and interpolate at a city's or a track's
    scale) and gets the values interpolated there, never before the vertex
    before it.
    """
    line = shapely.LineString(track.xy) if len(track.xy) > 1 else None
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(track.xy, axis=0).T))])
    here = np.array([line.project(shapely.Point(p)) if line is not None else 0.0 for p in xy])
    here = np.maximum.accumulate(here)
    same = [np.flatnonzero(np.hypot(*(track.xy - p).T) < 1e-10) for p in xy]
    times = [_instant(v) for v in track.time]
    ele: list[float | None] = []
    when: list[str | None] = []
    for k, d in enumerate(here):
        own = same[k]
        if own.size:
            j = int(own[np.argmin(np.abs(along[own] - d))])
            ele.append(track.ele[j])
            when.append(track.time[j])
            continue
        ele.append(_interpolate(d, along, track.ele))
        t = _interpolate(d, along, times)
        when.append(
            None
            if t is None
            else datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
        )
    return ele, when


def _interpolate(d: float, along: np.ndarray, values: list[float | None]) -> float | None:
    has = [(along[k], v) for k, v in enumerate(values) if v is not None]
    if not has:
        return None
    at, value = zip(*has, strict=True)
    return float(np.interp(d, at, value))


def _plain(v: Any) -> Any:
    if v is None or (isinstance(v, float) and v != v):
        return None
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (str, int, float, bool)):
        return v
    return str(v)


def _done(path: Path) -> set[int]:
    try:
        _, _, _, data = pyogrio.raw.read(path, columns=["ston_index"], read_geometry=False)
    except (pyogrio.errors.DataSourceError, pyogrio.errors.FieldError):
        raise BatchCliError(f"{path} has no ston_index column: it is not the output of ston batch") from None
    return {int(v) for v in data[0]}


class _Writer:
    """Results in input order: contiguous runs are written as they are complete."""

    def __init__(
        self, path: Path, driver: str, routes: Routes, append: bool, skip: set[int], keep_crs: bool = False
    ) -> None:
        self.path, self.driver, self.routes = path, driver, routes
        self.crs, self.fields = output_crs(driver, routes.crs, keep_crs), routes.fields
        self.rfc7946 = driver in _RFC7946 and not keep_crs
        self.can_append = driver in _APPENDS
        self.exists = append
        self.pending: dict[int, tuple[Any, dict[str, Any]]] = {}
        self.buffer: list[tuple[Any, dict[str, Any]]] = []
        self.skip = skip
        self.next = 0

    def add(self, index: int, geometry: Any, row: dict[str, Any]) -> None:
        self.pending[index] = (geometry, row)
        while self.next in self.pending or self.next in self.skip:
            if self.next in self.pending:
                self.buffer.append(self.pending.pop(self.next))
            self.next += 1
        if self.can_append and len(self.buffer) >= CHUNK:
            self.flush()

    def flush(self) -> None:
        if not self.buffer:
            return
        if self.driver == "GPX" and self.routes.points:
            self._flush_tracks()
            return
        geoms = [shapely.from_geojson(orjson.dumps(g)) if g else None for g, _ in self.buffer]
        geoms_arr = np.array(geoms, dtype=object)
        geoms_arr = shapes_from_lonlat(geoms_arr, self.crs)
        multi = self.routes.geometry_type == "MultiLineString"
        if not multi:  # a one-part MultiLineString fits a LineString layer as its part
            geoms_arr = np.array([_single(g) for g in geoms_arr], dtype=object)
        names = self.fields + _OUT_FIELDS
        data, mask = _columns([r for _, r in self.buffer], names)
        options: dict[str, Any] = (
            {"dataset_options": {"GPX_USE_EXTENSIONS": "YES"}}
            if self.driver == "GPX" and not self.exists
            else {}
        )
        if self.rfc7946 and not self.exists:
            options["layer_options"] = _RFC7946[self.driver]
        pyogrio.raw.write(
            self.path,
            np.array(shapely.to_wkb(geoms_arr), dtype=object),
            data,
            names,
            field_mask=mask,
            driver=self.driver,
            crs=self.crs.to_wkt(),
            geometry_type=self.routes.geometry_type,
            promote_to_multi=multi,
            append=self.exists,
            **options,
        )
        self.exists = True
        self.buffer = []

    def _flush_tracks(self) -> None:
        """GPX tracks as their points, so each keeps its ``ele`` and ``time``."""
        xy: list[np.ndarray] = []
        rows: list[dict[str, Any]] = []
        for number, (geometry, row) in enumerate(self.buffer):
            index = row["ston_index"]
            parts = _line_parts(geometry)
            track = self.routes.points.get(index)
            flat = np.concatenate(parts) if parts else np.zeros((0, 2))
            ele, when = (
                _carried(track, flat) if track is not None else ([None] * len(flat), [None] * len(flat))
            )
            k = 0
            for seg, part in enumerate(parts):
                for p in part:
                    xy.append(p)
                    rows.append(
                        {"track_fid": number, "track_seg_id": seg}
                        | {"ele": ele[k], "time": when[k], "track_name": row.get("name")}
                        | {f"track_{f}": row.get(f) for f in self.fields if f != "name"}
                        | {n: row.get(n) for n in _OUT_FIELDS}
                    )
                    k += 1
        names = ["track_fid", "track_seg_id", "ele", "time", "track_name"]
        names += [f"track_{f}" for f in self.fields if f != "name"] + _OUT_FIELDS
        data, mask = _columns(rows, names)
        pyogrio.raw.write(
            self.path,
            np.array(shapely.to_wkb(shapely.points(np.array(xy).reshape(-1, 2))), dtype=object),
            data,
            names,
            field_mask=mask,
            layer="track_points",
            driver="GPX",
            crs=LONLAT_CRS,
            geometry_type="Point",
            dataset_options={"GPX_USE_EXTENSIONS": "YES"},
        )
        self.exists = True
        self.buffer = []


def _single(g: Any) -> Any:
    if g is not None and g.geom_type == "MultiLineString" and shapely.get_num_geometries(g) == 1:
        return shapely.get_geometry(g, 0)
    return g


def _line_parts(geometry: dict[str, Any] | None) -> list[np.ndarray]:
    if not geometry:
        return []
    c = geometry["coordinates"]
    parts = c if geometry["type"] == "MultiLineString" else [c]
    return [np.asarray(part, dtype=float)[:, :2] for part in parts if part]


_INTEGER = {"ston_index", "sweeps", "track_fid", "track_seg_id"}
_REAL = {"length_before_m", "length_m", "ele"}


def _columns(rows: list[dict[str, Any]], names: list[str]) -> tuple[list[np.ndarray], list[Any]]:
    """Each field's values, typed, and a mask where a value is missing: nulls, not sentinels."""
    data: list[np.ndarray] = []
    mask: list[Any] = []
    for n in names:
        values = [r.get(n) for r in rows]
        missing = np.array([v is None for v in values], dtype=bool)
        if n in _INTEGER:
            data.append(np.array([0 if v is None else v for v in values], dtype=np.int64))
        elif n in _REAL:
            data.append(np.array([0.0 if v is None else v for v in values], dtype=float))
        else:
            data.append(np.array(values, dtype=object))
            missing = np.zeros(len(values), dtype=bool)  # object columns carry None themselves
        mask.append(missing if missing.any() else None)
    return data, mask


@contextmanager
def _bar(total: int, enabled: bool) -> Iterator[Callable[[], None] | None]:
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(
        TextColumn("[bold]batch"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        transient=True,
    ) as bar:
        task = bar.add_task("batch", total=total, rate="")
        t0 = time.perf_counter()

        def step() -> None:
            bar.advance(task)
            done = bar.tasks[0].completed
            bar.update(task, rate=f"{done / max(time.perf_counter() - t0, 1e-9):.1f} routes/s")

        yield step


def run(args: argparse.Namespace) -> None:
    if (args.obstacles is None) == (args.layer is None):
        raise BatchCliError("give --obstacles FILE or --layer NAME, not both and not neither")
    if args.workers is not None and args.scheduler is not None:
        raise BatchCliError("give --workers or --scheduler, not both")
    routes = _read_routes(args.routes, args.routes_layer, plans=args.mode == "route")
    items, fields = routes.items, routes.fields
    out = Path(args.output)
    try:
        driver = args.driver or pyogrio.detect_write_driver(str(out))
    except ValueError as e:
        raise BatchCliError(f"{out}: {e}; name the format with --format") from None
    skip: set[int] = set()
    if args.resume and out.exists():
        skip = _done(out)
        if driver not in _APPENDS:
            raise BatchCliError(
                f"--resume needs a format that can append ({', '.join(sorted(_APPENDS))}), not {driver}"
            )
    elif out.exists():
        out.unlink()
    todo = [it for it in items if it[0] not in skip]
    options = {
        k: v
        for k in ("schedule", "clearance_m", "max_sweeps", "deadline_ms", "on_crossing")
        if (v := getattr(args, k)) is not None
    }
    if args.mode == "route" and "on_crossing" in options:
        raise BatchCliError("--on-crossing is tighten's and smooth's: a planned path crosses nothing")
    if args.mode == "tighten" and "clearance_m" in options:
        raise BatchCliError("--clearance-m is smooth's and route's option")
    if args.server and not args.layer:
        raise BatchCliError("--server gives a layer: name it with --layer")
    where = (args.obstacles, args.obstacles_layer, args.layer, args.data_dir, args.database_url, args.server)
    spec = Spec(args.mode, options, *where)
    if args.keep_crs and driver not in _RFC7946:
        raise BatchCliError(f"--keep-crs is for GeoJSON output; {driver} is written in its own CRS already")
    writer = _Writer(out, driver, routes, bool(skip), skip, keep_crs=args.keep_crs)
    errors_path = Path(args.errors or f"{out}.errors.csv")
    failures: list[list[Any]] = []
    t0 = time.perf_counter()
    with _bar(len(todo), sys.stderr.isatty() and not args.quiet) as step, _cluster(args) as client:
        answers = run_dask(spec, todo, client) if client is not None else run_local(spec, todo)
        inputs = dict(todo)
        for index, answer in answers:
            props = answer["properties"]
            problem = props.get("problem")
            row = {f: props.get(f) for f in fields}
            row["ston_index"] = index
            if problem is None:
                d = props["diagnostics"]
                row |= {
                    # A plan's route is only its two ends: it has no length before.
                    "length_before_m": props.get("input_length_m"),
                    "length_m": props["length_m"],
                    "sweeps": d["sweeps"],
                    "stop_reason": d["stop_reason"],
                }
                geometry = answer["geometry"]
            else:
                row["error"] = for_cli(problem["detail"])
                geometry = inputs[index]["geometry"]
                failures.append([index, problem["status"], problem["title"], row["error"]])
            writer.add(index, geometry, row)
            if step:
                step()
    writer.flush()
    if failures:
        with errors_path.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator=os.linesep)
            w.writerow(["ston_index", "status", "title", "detail"])
            w.writerows(sorted(failures))
    dt = time.perf_counter() - t0
    print(
        f"{len(todo) - len(failures)} routes solved, {len(failures)} failed"
        + (f" (see {errors_path})" if failures else "")
        + (f", {len(skip)} already done" if skip else "")
        + f", in {dt:.1f} s ({len(todo) / max(dt, 1e-9):.1f} routes/s); wrote {out}",
        file=sys.stderr,
    )


@contextmanager
def _cluster(args: argparse.Namespace) -> Iterator[Any]:
    if args.workers is None and args.scheduler is None:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ModuleNotFoundError:
        raise BatchCliError(
            f"--workers and --scheduler need dask.distributed: pip install '{DISTRIBUTION}[fleet]'"
        ) from None
    if args.scheduler is not None:
        with Client(args.scheduler) as client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=args.workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=":0",
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client
