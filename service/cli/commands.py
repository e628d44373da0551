"""``ston``: tighten, smooth and hull GeoJSON (or any file GDAL reads) from the command line, plot them, or serve.

The commands run the same pipeline as the web service (parsing, CRS
handling, obstacle sampling and checks), in process.  Errors in the input
are one line on stderr and exit status 2; a progress bar with the sweep
and the current length shows on a terminal and stays quiet otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib.metadata import version
from pathlib import Path
from typing import Any, get_args

from ston_core.errors import EngineError

from .. import DISTRIBUTION
from ..errors import BadCRS
from ..layers import open_layers
from ..pipeline.options import SCHEDULES, RouteOptions, SmoothOptions, TightenOptions, describe
from ..problems import from_core
from ..settings import offline, serve_arguments
from ..units import LONLAT_CRS
from . import batch, layer
from ._words import for_cli

EXIT_INPUT = 2
EXIT_SOFTWARE = 70  # sysexits EX_SOFTWARE: the solver failed, not the input


class CliError(Exception):
    """A problem with the user's files or arguments: reported in one line."""


# The service's messages name its endpoints; a CLI user is told the command that does the same.
JSON_SUFFIXES = (".json", ".geojson")  # read as JSON; any other file through GDAL


def _read(path: str, what: str, crs: str = LONLAT_CRS, quiet: bool = True) -> Any:
    """The GeoJSON of ``path`` (``-``: stdin) as the request takes it: a ``.json`` or
    ``.geojson`` file as it is, in ``crs``; any other file GDAL reads (GPX, GeoPackage, a
    shapefile, KML, ...) as its features, taken from its own CRS into ``crs``."""
    if path != "-" and not path.lower().endswith(JSON_SUFFIXES):
        return _read_gdal(path, what, crs, quiet)
    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise CliError(f"cannot read {what} {path!r}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise CliError(f"{what} {path!r} is not UTF-8 text") from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except ValueError as e:
        raise CliError(f"{what} {path!r} is not valid JSON: {e}") from None


def _read_gdal(path: str, what: str, crs: str, quiet: bool) -> Any:
    """A file GDAL reads, as GeoJSON in ``crs``: one feature for a route file that holds one (a
    FeatureCollection otherwise), each feature's id its FID.  A GPX route file is read from its
    tracks, or else its routes; a GPX obstacles file from its waypoints; any other file from its
    one layer (an OpenStreetMap extract from its ``multipolygons``)."""
    import numpy as np
    import pyogrio
    import pyogrio.raw
    import shapely
    from pyproj import Transformer
    from pyproj.exceptions import CRSError

    from ..geo.projection import parse_crs
    from ..pipeline.imports import READ_ERRORS, only_layer
    from ..problems import Problem

    route = what.startswith("route")
    try:
        if path.lower().endswith(".gpx"):
            name: str | None = batch.gpx_routes(path) if route else "waypoints"
        else:
            name = only_layer(path, "give a file of one (ogr2ogr -sql, or QGIS's export of one layer)")
        info = pyogrio.read_info(path, layer=name)
        _, fids, wkb, _ = pyogrio.raw.read(path, layer=name, read_geometry=True, return_fids=True)
    except READ_ERRORS as e:
        raise CliError(f"cannot read {what} {path!r}: {e}") from None
    except Problem as p:  # several layers
        raise CliError(f"{what} {for_cli(p.detail)}") from None
    try:
        source = parse_crs(info.get("crs") or LONLAT_CRS)
        target = parse_crs(crs)
    except (BadCRS, CRSError) as e:
        raise CliError(f"{what} {path!r}: its CRS cannot be read: {e}") from None
    geoms = shapely.from_wkb(wkb)
    if not source.equals(target):
        t = Transformer.from_crs(source, target, always_xy=True)

        def move(xyz: Any) -> Any:
            x, y = t.transform(xyz[:, 0], xyz[:, 1])
            return np.column_stack([x, y, *([xyz[:, 2]] if xyz.shape[1] > 2 else [])])

        geoms = shapely.transform(geoms, move, include_z=bool(shapely.has_z(geoms).any()))
        if not quiet:
            print(
                f"ston: note: {what} {path!r} is in {source.to_string()}: taken into {crs}", file=sys.stderr
            )
    feats = [
        {"type": "Feature", "id": int(fid), "properties": {}, "geometry": json.loads(shapely.to_geojson(g))}
        for fid, g in zip(fids.tolist(), geoms, strict=True)
        if g is not None
    ]
    if route and len(feats) == 1:
        return feats[0]
    return {"type": "FeatureCollection", "features": feats}


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a valid JSON number")


@contextmanager
def _progress(label: str, enabled: bool) -> Iterator[Callable[[int, float, Any], None] | None]:
    """A rich progress bar on a terminal; None (no output) otherwise."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    cols = (
        TextColumn(f"[bold]{label}"),
        BarColumn(),
        TextColumn("sweep {task.completed:.0f}"),
        TextColumn("length {task.fields[length]}"),
        TimeElapsedColumn(),
    )
    with Progress(*cols, transient=True) as bar:
        task = bar.add_task(label, total=None, length="-")

        def update(sweep: int, length: float, _coordinates: Any = None) -> None:
            bar.update(task, completed=sweep, length=f"{length:,.2f} m")

        yield update


def _options(args: argparse.Namespace, names: tuple[str, ...]) -> dict[str, Any]:
    opts = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    if getattr(args, "snapshots", None):
        opts["snapshots"] = [int(s) for s in args.snapshots.split(",") if s.strip()]
    return opts


def _position(text: str, what: str) -> list[float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"{what} {text!r} is not X,Y (two numbers in --crs, e.g. 13.3880,52.5160)") from None
    return [x, y]


def _body(args: argparse.Namespace, names: tuple[str, ...]) -> dict[str, Any]:
    """The request body the command sends, in process or to ``--server``."""
    if args.command == "route":
        if (args.obstacles is None) == (args.layer is None):
            raise CliError("give an OBSTACLES file or --layer NAME, not both and not neither")
        return {
            "from": _position(args.start, "FROM"),
            "to": _position(args.goal, "TO"),
            "obstacles": {"layer": args.layer}
            if args.layer
            else _read(args.obstacles, "obstacles file", args.crs, args.quiet),
            "crs": args.crs,
            "options": _options(args, ("alternatives", "clearance_m", "deadline_ms", "max_sweeps", "verify")),
        }
    if args.command == "hull":
        return {
            "points": _read(args.points, "points file", args.crs, args.quiet),
            "crs": args.crs,
            "options": _options(args, ("deadline_ms", "max_sweeps")),
        }
    name = getattr(args, "layer", None)  # ston plot has no --layer
    if (args.obstacles is None) == (name is None):
        raise CliError("give an OBSTACLES file or --layer NAME, not both and not neither")
    return {
        "route": _read(args.route, "route file", args.crs, getattr(args, "quiet", True)),
        "obstacles": {"layer": name}
        if name
        else _read(args.obstacles, "obstacles file", args.crs, getattr(args, "quiet", True)),
        "crs": args.crs,
        "options": _options(args, names),
    }


def _names(command: str) -> tuple[str, ...]:
    names: tuple[str, ...] = (
        "beta",
        "epsilon",
        "deadline_ms",
        "max_sweeps",
        "densify_m",
        "verify",
        "on_crossing",
    )
    return names + (("clearance_m",) if command == "smooth" else ("schedule",))


def _post(server: str, command: str, body: dict[str, Any]) -> dict[str, Any]:
    """The command's request answered by a STON service: ``POST {server}/v1/{command}``."""
    import urllib.request

    url = f"{server.rstrip('/')}/v1/{command}"
    req = urllib.request.Request(
        url,
        data=json.dumps(body, allow_nan=False).encode(),
        method="POST",
        headers={"Content-Type": "application/json", "Accept": "application/geo+json"},
    )
    try:
        answer: dict[str, Any] = json.loads(layer.fetch(req, 3600))
    except layer.ServerError as e:
        raise CliError(f"{url}: {for_cli(str(e))}") from None
    return answer


def _run(args: argparse.Namespace) -> dict[str, Any]:
    from ..pipeline import stages
    from ..pipeline.clock import Clock
    from ..problems import Problem

    if getattr(args, "server", None):
        if getattr(args, "data_dir", None) or getattr(args, "database_url", None):
            raise CliError("--server solves on the server: its layers are the server's, not --data-dir's")
        return _post(args.server, args.command, _body(args, _names(args.command)))

    settings = offline()
    if args.deadline_ms is not None and args.deadline_ms > settings.max_deadline_ms:
        raise CliError(
            f"--deadline-ms {args.deadline_ms} is above the most a run may take, {settings.max_deadline_ms} ms (a day)"
        )
    show = sys.stderr.isatty() and not args.quiet
    try:
        doc = _body(args, _names(args.command))
        if args.command == "hull":
            with _progress("hull", show) as cb:
                return stages.hull(doc, stages.Call(settings, Clock(), cb))
        if args.command == "route":
            from ..pipeline import plan

            layers = open_layers(args.data_dir, args.database_url) if args.layer else None
            return plan.route(doc, stages.Call(settings, Clock(), None, layers=layers))
        name = getattr(args, "layer", None)
        layers = open_layers(args.data_dir, args.database_url) if name else None
        with _progress(args.command, show) as cb:
            return stages.MODES[args.command].work(doc, stages.Call(settings, Clock(), cb, layers=layers))
    except Problem as p:
        raise CliError(for_cli(p.detail)) from None


def _write(feature: dict[str, Any], out: str | None) -> None:
    text = json.dumps(feature, allow_nan=False)
    if out in (None, "-"):
        sys.stdout.write(text + "\n")
        return
    try:
        Path(out).write_text(text + "\n", encoding="utf-8")
    except OSError as e:
        raise CliError(f"cannot write {out!r}: {e.strerror or e}") from None


def _summary(feature: dict[str, Any]) -> str:
    """One line for a person: lengths on the ground, how it stopped, and the CRSs by their full names."""
    if feature.get("type") == "FeatureCollection":  # ston route: the paths, shortest first
        d = feature["diagnostics"]
        lengths = ", ".join(f"{f['properties']['length_m']:,.2f} m" for f in feature["features"])
        proof = "proven shortest" if d["proven"] else "not proven: the corridor may be too small"
        return f"{d['found']} path{'s' if d['found'] != 1 else ''}: {lengths}; {proof}; {_crs_name(d['crs'])}"
    p = feature["properties"]
    d = p["diagnostics"]
    if "length_m" in p:
        head = f"{p['input_length_m']:,.2f} m -> {p['length_m']:,.2f} m on the ground, {len(p['bends']) - 2} bends"
    else:
        head = f"area {p['area_m2']:,.1f} m2, perimeter {p['perimeter_m']:,.2f} m, {d['vertices']} vertices"
    sweeps = f"{d['sweeps']} sweep{'s' if d['sweeps'] != 1 else ''}"
    return f"{head}; {sweeps}, {d['stop_reason']}; {_crs_name(d['crs'])}; solved in {d['working_crs']}"


def _crs_name(text: str) -> str:
    from pyproj import CRS

    try:
        return f"{text} ({CRS.from_user_input(text).name})"
    except Exception:
        return text


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="ston",
        description="Tighten, smooth and hull GeoJSON with the STON network (shortest homotopic paths).",
        epilog="Coordinates are read and written in --crs (default EPSG:4326, lon/lat). "
        "Exit status: 0 done, 2 bad input or arguments.",
    )
    ap.add_argument("--version", action="version", version=f"%(prog)s {version(DISTRIBUTION)}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--crs", default=LONLAT_CRS, help=f"CRS of every coordinate (default {LONLAT_CRS})")
        p.add_argument(
            "--deadline-ms",
            type=int,
            dest="deadline_ms",
            help="stop after this many milliseconds (default an hour, at most a day)",
        )
        p.add_argument("--max-sweeps", type=int, dest="max_sweeps", help="stop after this many sweeps")
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no warnings, no summary")
        p.add_argument(
            "--server",
            help="solve on this STON service, e.g. http://localhost:8000 (--layer is then its layer)",
        )

    def path_opts(p: argparse.ArgumentParser, smooth: bool) -> None:
        p.add_argument(
            "route",
            metavar="ROUTE",
            help="a LineString, or a Feature holding one, as GeoJSON ('-' for stdin) or any file GDAL "
            "reads (a GPX track, a GeoPackage, ...: taken from its own CRS into --crs)",
        )
        p.add_argument(
            "obstacles",
            metavar="OBSTACLES",
            nargs="?",
            help="points, lines and polygons, as GeoJSON or any file GDAL reads",
        )
        p.add_argument("--layer", help="a stored obstacle layer in place of OBSTACLES (see `ston layer`)")
        layer.store_arguments(p)
        model = SmoothOptions if smooth else TightenOptions
        p.add_argument("--beta", type=float, help=describe(model, "beta"))
        p.add_argument("--epsilon", type=float, help=describe(model, "epsilon"))
        p.add_argument(
            "--densify-m",
            type=float,
            dest="densify_m",
            help="ignored (deprecated): obstacles are solved on their vertices",
        )
        p.add_argument(
            "--verify", action="store_true", default=None, help="compare with the exact shortest path"
        )
        p.add_argument("--snapshots", help="comma-separated sweeps to record, e.g. 1,2,5")
        p.add_argument(
            "--on-crossing",
            dest="on_crossing",
            choices=get_args(model.model_fields["on_crossing"].annotation),
            help=describe(model, "on_crossing"),
        )
        if smooth:
            p.add_argument(
                "--clearance-m", type=float, dest="clearance_m", help=describe(SmoothOptions, "clearance_m")
            )
        else:
            p.add_argument("--schedule", choices=SCHEDULES, help=describe(TightenOptions, "schedule"))
        common(p)

    solvers = (
        (
            "tighten",
            "shortest path homotopic to the route",
            "Shortest path homotopic to ROUTE among OBSTACLES.",
        ),
        (
            "smooth",
            "a smooth shorter path, with an optional clearance",
            "A smooth shorter path (STON stopped early), optionally keeping a clearance.",
        ),
        (
            "hull",
            "convex hull of every vertex",
            "Convex hull of every vertex in POINTS, by STON as a closed band.",
        ),
    )
    for name, summary, description in solvers:
        p = sub.add_parser(name, help=summary, description=description)
        if name == "hull":
            p.add_argument("points", metavar="POINTS.geojson", help="any GeoJSON ('-' for stdin)")
            p.add_argument("-o", "--output", help="write the result Feature here (default stdout)")
            common(p)
        else:
            path_opts(p, smooth=name == "smooth")
            p.add_argument("-o", "--output", help="write the result Feature here (default stdout)")
    p = sub.add_parser(
        "route",
        help="the shortest path between two points, and alternatives",
        description="Plan the shortest path from FROM to TO among OBSTACLES (or --layer), and up to "
        "--alternatives paths in other homotopy classes, each made taut by STON.",
    )
    p.add_argument("start", metavar="FROM", help="X,Y in --crs, e.g. 13.3880,52.5160")
    p.add_argument("goal", metavar="TO", help="X,Y in --crs")
    p.add_argument(
        "obstacles", metavar="OBSTACLES.geojson", nargs="?", help="any GeoJSON: points, lines, polygons"
    )
    p.add_argument("--layer", help="a stored obstacle layer in place of OBSTACLES (see `ston layer`)")
    layer.store_arguments(p)
    p.add_argument("--alternatives", type=int, help="how many paths, 1 to 5 (default 1)")
    p.add_argument(
        "--clearance-m", type=float, dest="clearance_m", help=describe(RouteOptions, "clearance_m")
    )
    p.add_argument(
        "--verify", action="store_true", default=None, help="compare each with the exact reference"
    )
    p.add_argument("-o", "--output", help="write the FeatureCollection here (default stdout)")
    common(p)
    p = sub.add_parser(
        "plot",
        help="draw a PNG like the paper's figures",
        description="Solve and draw obstacles, the initial path, chosen sweeps and the final path to a PNG.",
    )
    p.add_argument("mode", choices=["tighten", "smooth", "hull"], help="what to solve")
    p.add_argument(
        "inputs", nargs="+", metavar="FILE", help="ROUTE OBSTACLES for tighten and smooth, POINTS for hull"
    )
    p.add_argument("-o", "--output", required=True, help="the PNG to write")
    p.add_argument("--snapshots", help="sweeps to draw, coloured by sweep (default every sweep up to 199)")
    p.add_argument("--schedule", choices=SCHEDULES, help="tighten's schedule (paper shows the gradual run)")
    p.add_argument("--title", help="figure title")
    p.add_argument("--clearance-m", type=float, dest="clearance_m", help="for smooth")
    common(p)
    layer.add_parser(sub)
    batch.add_parser(sub)
    v = sub.add_parser(
        "serve", help="run the web service", description="Run the web service, as `python -m service` does."
    )
    serve_arguments(v)
    return ap


def _plot(args: argparse.Namespace) -> None:
    """``ston plot``: solve as the matching command would, then draw the answer."""
    mode = args.mode
    want = 1 if mode == "hull" else 2
    if len(args.inputs) != want:
        raise CliError(f"ston plot {mode} takes {want} file{'s' if want > 1 else ''}, got {len(args.inputs)}")
    try:  # before the solve: say what to install at once
        import matplotlib

        from .plot import draw
    except ModuleNotFoundError as e:
        if e.name is None or not e.name.startswith("matplotlib"):
            raise
        raise CliError(f"ston plot needs matplotlib: pip install '{DISTRIBUTION}[cli]'") from None
    for name in ("beta", "epsilon", "densify_m", "verify", "schedule", "on_crossing"):
        setattr(args, name, getattr(args, name, None))
    args.command = mode
    # Every sweep up to 200, coloured by sweep: the paper's figures, without a label per line.
    args.snapshots = args.snapshots or ",".join(str(k) for k in range(1, 200))
    if mode == "hull":
        args.points = args.inputs[0]
        obstacles, route = _read(args.points, "points file"), None
    else:
        args.route, args.obstacles = args.inputs
        obstacles, route = _read(args.obstacles, "obstacles file"), _read(args.route, "route file")
    feature = _run(args)
    clearance = getattr(args, "clearance_m", None) if mode == "smooth" else None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ax = draw(feature, obstacles=obstacles, route=route, clearance_m=clearance, title=args.title)
    try:
        ax.figure.savefig(args.output)
    except OSError as e:
        raise CliError(f"cannot write {args.output!r}: {e.strerror or e}") from None
    finally:
        plt.close(ax.figure)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "serve":
            from ..web import launcher  # the one command that needs the web service

            launcher.serve(args.host, args.port, args.workers)
            return 0
        if args.command == "layer":
            layer.run(args)
            return 0
        if args.command == "batch":
            batch.run(args)
            return 0
        if args.command == "plot":
            _plot(args)
            return 0
        feature = _run(args)
        _write(feature, args.output)
        if not args.quiet:
            d = feature["diagnostics"] if "diagnostics" in feature else feature["properties"]["diagnostics"]
            for w in d["warnings"]:
                print(f"ston: warning: {for_cli(w)}", file=sys.stderr)
            if args.output not in (None, "-"):
                print(_summary(feature), file=sys.stderr)
        return 0
    except (CliError, layer.LayerCliError, batch.BatchCliError) as e:
        print(f"ston: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except EngineError as e:
        print(f"ston: error: {from_core(e).detail}", file=sys.stderr)
        return EXIT_SOFTWARE
    except KeyboardInterrupt:
        print("ston: interrupted", file=sys.stderr)
        return 130
