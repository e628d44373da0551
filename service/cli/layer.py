"""``ston layer``: import, list and remove obstacle layers, in a local store or on a server.

Locally the store is the one the service would open: GeoPackage files under
``--data-dir`` (``STON_DATA_DIR``), or PostGIS with ``--database-url``
(``STON_DATABASE_URL``).  With ``--server`` the layer goes over HTTP, with
the bearer token of ``--token`` or ``STON_ADMIN_TOKEN``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from ..layers import open_layers
from ..settings import Settings


class LayerCliError(Exception):
    pass


class ServerError(Exception):
    """A STON service's refusal (its status and problem detail) or its absence (no status)."""

    def __init__(self, code: int | None, detail: str) -> None:
        super().__init__(f"{code} {detail}" if code is not None else detail)
        self.code, self.detail = code, detail


def fetch(req: urllib.request.Request, timeout: float) -> bytes:
    """The body a STON service answers ``req`` with; ServerError when it refuses or is not there."""
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            body: bytes = r.read()
            return body
    except urllib.error.HTTPError as e:
        try:
            detail = str(json.loads(e.read())["detail"])
        except (ValueError, KeyError):
            detail = str(e.reason)
        raise ServerError(e.code, detail) from None
    except urllib.error.URLError as e:
        raise ServerError(None, str(e.reason)) from None


OSM_ATTRIBUTION = "© OpenStreetMap contributors, ODbL 1.0"


def attribution(path: str, given: str | None) -> str:
    """The credit line a layer imported from ``path`` carries: the one given, or OpenStreetMap's
    for an OpenStreetMap extract, whose licence asks for it."""
    if given is not None:
        return given
    low = path.lower()
    return OSM_ATTRIBUTION if low.endswith((".osm.pbf", ".osm", ".pbf")) else ""


def store_arguments(p: argparse.ArgumentParser) -> None:
    """Where a local layer store is: ``--data-dir`` or ``--database-url``."""
    p.add_argument(
        "--data-dir", dest="data_dir", help="local GeoPackage store (default STON_DATA_DIR or ./data)"
    )
    p.add_argument("--database-url", dest="database_url", help="local PostGIS store (STON_DATABASE_URL)")


def add_parser(sub: Any) -> None:
    lp = sub.add_parser(
        "layer",
        help="import, list and remove obstacle layers",
        description="Obstacle layers stored once and referenced by name (see docs/guides/layers.md).",
    )
    lsub = lp.add_subparsers(dest="layer_command", required=True, metavar="ACTION")

    def where(p: argparse.ArgumentParser) -> None:
        store_arguments(p)
        p.add_argument("--server", help="a STON service's base URL, e.g. http://localhost:8000")
        p.add_argument("--token", help="bearer token for writes to --server (default STON_ADMIN_TOKEN)")

    imp = lsub.add_parser(
        "import",
        help="store the features of a file as a layer",
        description="Read FILE with GDAL (GeoPackage, Shapefile, FlatGeobuf, GeoJSON, an OSM extract's "
        "multipolygons, ...), repair it and store it as layer NAME.",
    )
    imp.add_argument("name", metavar="NAME")
    imp.add_argument("file", metavar="FILE")
    imp.add_argument(
        "--source-layer",
        dest="source_layer",
        help="the file's layer to read (e.g. multipolygons of an .osm.pbf)",
    )
    # --layer names a stored layer in every other command; here it was once the file's layer.
    imp.add_argument("--layer", dest="old_layer", help=argparse.SUPPRESS)
    imp.add_argument("--crs", help="the file's CRS, when it does not say")
    imp.add_argument(
        "--attribution",
        help="the data's credit line, shown with the layer (default for .osm.pbf and .osm: "
        f"{OSM_ATTRIBUTION!r})",
    )
    imp.add_argument("--id-field", dest="id_field", help="the attribute that holds each feature's id")
    imp.add_argument("--where", help='an OGR SQL filter, e.g. "building IS NOT NULL"')
    imp.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    where(imp)
    ls = lsub.add_parser("ls", help="list the layers")
    where(ls)
    rm = lsub.add_parser("rm", help="remove a layer")
    rm.add_argument("name", metavar="NAME")
    where(rm)


def run(args: argparse.Namespace) -> None:
    from ..layers import check_name
    from ..problems import Problem

    try:
        if args.layer_command in ("import", "rm"):
            check_name(args.name)
        if args.layer_command == "import":
            _import(args)
        elif args.layer_command == "ls":
            metas = (
                _remote(args, "GET", "")["layers"]
                if args.server
                else [m.doc() for m in _local(args).store.list()]
            )
            if not metas:
                print(f"no layers are stored in {_where(args)}", file=sys.stderr)
            for m in metas:
                types = ", ".join(f"{k} {v}" for k, v in m["geometry_types"].items())
                print(f"{m['name']}\t{m['version']}\t{m['features']} features\t{types}\t{m['created']}")
        else:
            if args.server:
                _remote(args, "DELETE", f"/{args.name}")
            elif not _local(args).store.delete(args.name):
                raise LayerCliError(f"no layer named {args.name!r}")
            print(f"removed layer {args.name}", file=sys.stderr)
    except Problem as p:
        raise LayerCliError(p.detail) from None


def _where(args: argparse.Namespace) -> str:
    """The store a command works on, as a person would name it."""
    if args.server:
        return args.server
    s = Settings()
    if args.database_url or s.database_url:
        return (
            "the PostGIS store of --database-url"
            if args.database_url
            else "the PostGIS store of STON_DATABASE_URL"
        )
    return f"{args.data_dir or s.data_dir}"


def _local(args: argparse.Namespace) -> Any:
    layers = open_layers(args.data_dir, args.database_url)
    state = layers.store.state()
    if not state["ok"]:
        raise LayerCliError(state["detail"])
    return layers


@contextmanager
def _bar(enabled: bool) -> Iterator[Callable[[str, int, int], None] | None]:
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        transient=True,
    ) as bar:
        tasks: dict[str, Any] = {}

        def update(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total or None)
            bar.update(tasks[stage], completed=done, total=total or None)

        yield update


def _import(args: argparse.Namespace) -> None:
    from ..pipeline.imports import file_importer

    s = Settings()
    if args.old_layer is not None:
        if args.source_layer is not None:
            raise LayerCliError("give the file's layer once, as --source-layer")
        print("ston: warning: --layer is now --source-layer here (the file's layer)", file=sys.stderr)
        args.source_layer = args.old_layer
    t0 = time.perf_counter()
    with _bar(sys.stderr.isatty() and not args.quiet) as progress:
        source = file_importer(
            args.file,
            args.source_layer,
            s.max_layer_features,
            crs=args.crs,
            id_field=args.id_field,
            where=args.where,
            progress=progress,
        )
        credit = attribution(args.file, args.attribution)
        if args.server:
            query = f"?attribution={urllib.parse.quote(credit)}" if credit else ""
            meta = _remote(args, "PUT", f"/{args.name}{query}", raw=_collection(source))
            total = time.perf_counter() - t0
            meshed = "built by the server, in the background"
        else:
            from ..layers.model import Attributed

            layers = _local(args)
            # Read, repaired and written a chunk at a time: the file is never all in memory.
            stored = layers.call(layers.store.put, args.name, Attributed(source, credit))[0]
            meta = stored.doc()
            total = time.perf_counter() - t0
            meshed = _mesh(layers, stored, s)
    rate = meta["features"] / total if total > 0 else 0.0
    print(json.dumps(meta, indent=2))
    print(
        f"imported {meta['features']} features into {meta['store']} layer {meta['name']} "
        f"in {total:.1f} s ({rate:,.0f} rows/s); navigation mesh: {meshed}",
        file=sys.stderr,
    )


def _mesh(layers: Any, meta: Any, s: Settings) -> str:
    """The version's navigation mesh, built here and stored beside it, so that a server on the
    same store plans on it from its first request; what became of it, in words."""
    from ..layers.meshes import NotMeshed, build, dump

    t0 = time.perf_counter()
    try:
        lm = build(layers.store, meta, s.max_mesh_vertices)
    except NotMeshed as e:
        return f"none ({e}): plans through it search corridors"
    layers.store.put_mesh(meta, dump(lm))
    return f"built in {time.perf_counter() - t0:.1f} s ({len(lm.mesh.tris):,} triangles) and stored"


def _collection(source: Any) -> bytes:
    """The importer's features as a FeatureCollection body, written chunk by chunk as bytes."""
    import io

    import shapely

    out = io.BytesIO()
    out.write(b'{"type":"FeatureCollection","features":[')
    first = True
    for chunk in source.chunks():
        for i, p, g in zip(chunk.id_json(), chunk.props, shapely.to_geojson(chunk.geoms), strict=True):
            out.write((b"" if first else b",") + b'{"type":"Feature","id":' + i + b',"properties":' + p)
            out.write(b',"geometry":' + g.encode() + b"}")
            first = False
    out.write(b"]}")
    return out.getvalue()


def _remote(
    args: argparse.Namespace, method: str, path: str, body: Any = None, raw: bytes | None = None
) -> Any:
    url = args.server.rstrip("/") + "/v1/layers" + path
    headers = {"Accept": "application/json"}
    data = raw
    if body is not None:
        data = json.dumps(body).encode()
    if data is not None:
        headers["Content-Type"] = "application/json"
    if method != "GET":
        token = args.token or os.environ.get("STON_ADMIN_TOKEN")
        if not token:
            raise LayerCliError("writes to a server need --token or STON_ADMIN_TOKEN")
        headers["Authorization"] = f"Bearer {token}"
    req = urllib.request.Request(url, data=data, method=method, headers=headers)
    try:
        raw = fetch(req, 600)
    except ServerError as e:
        raise LayerCliError(f"{method} {url}: {e}") from None
    return json.loads(raw) if raw else None
