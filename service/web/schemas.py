"""The documented shapes of bodies and responses.

Options are validated with the models of :mod:`service.pipeline.options`.  Geometry is parsed by
:mod:`service.geo.geojson`; the GeoJSON models here only document it in OpenAPI.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Path
from pydantic import BaseModel, ConfigDict, Field

from ..geo.projection import MAX_CRS_CHARS
from ..layers.model import NAME
from ..pipeline.options import MAX_DEADLINE_MS, HullOptions, RouteOptions, SmoothOptions, TightenOptions
from ..pipeline.refs import MAX_ITEMS
from ..units import LONLAT_CRS

# -- GeoJSON (RFC 7946), as the parser in service.geo.geojson reads it.  Foreign members are
# allowed, as the RFC allows them; what no schema can say (coordinates within the CRS's range,
# rings that close, polygons that do not cross themselves) is answered 422 with a pointer.

PositionIn = Annotated[list[float], Field(min_length=2, max_length=3, description="x, y and an optional z")]
Ring = Annotated[list[PositionIn], Field(min_length=4, description="closed: its last position is its first")]
Line = Annotated[list[PositionIn], Field(min_length=2)]


class _GeoJSON(BaseModel):
    model_config = ConfigDict(extra="allow")

    bbox: Any = Field(None, description="ignored: the service works the extent out itself")


class PointIn(_GeoJSON):
    type: Literal["Point"]
    coordinates: PositionIn


class MultiPointIn(_GeoJSON):
    type: Literal["MultiPoint"]
    coordinates: list[PositionIn]


class LineStringIn(_GeoJSON):
    type: Literal["LineString"]
    coordinates: Line


class MultiLineStringIn(_GeoJSON):
    type: Literal["MultiLineString"]
    coordinates: list[Line]


class PolygonIn(_GeoJSON):
    type: Literal["Polygon"]
    coordinates: Annotated[list[Ring], Field(min_length=1)]


class MultiPolygonIn(_GeoJSON):
    type: Literal["MultiPolygon"]
    coordinates: list[Annotated[list[Ring], Field(min_length=1)]]


class GeometryCollectionIn(_GeoJSON):
    type: Literal["GeometryCollection"]
    geometries: list[GeometryIn]


GeometryIn = Annotated[
    PointIn
    | MultiPointIn
    | LineStringIn
    | MultiLineStringIn
    | PolygonIn
    | MultiPolygonIn
    | GeometryCollectionIn,
    Field(discriminator="type"),
]


class _FeatureIn(_GeoJSON):
    """What every Feature has besides its geometry (RFC 7946 3.2)."""

    type: Literal["Feature"]
    properties: dict[str, Any] | None = None
    id: str | float | None = None


class FeatureIn(_FeatureIn):
    geometry: GeometryIn | None


class FeatureCollectionIn(_GeoJSON):
    type: Literal["FeatureCollection"]
    features: list[FeatureIn]


Geometry = Annotated[GeometryIn | FeatureIn | FeatureCollectionIn, Field(description="any GeoJSON object")]


class RouteLineFeature(_FeatureIn):
    geometry: Annotated[LineStringIn | MultiLineStringIn, Field(discriminator="type")]


class RouteCollection(_GeoJSON):
    type: Literal["FeatureCollection"]
    features: list[RouteLineFeature] = Field(min_length=1, max_length=1, description="the route")


RouteIn = Annotated[
    LineStringIn | MultiLineStringIn | RouteLineFeature | RouteCollection,
    Field(
        description="a LineString (a MultiLineString when it is cut at the antimeridian), a Feature "
        "holding one, or a FeatureCollection of that one Feature"
    ),
]


LAYER_NAME_PATTERN = f"^{NAME.pattern}$"
_NUMBER = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
BBOX_PATTERN = f"^{_NUMBER}(?:,{_NUMBER}){{3}}$"  # four JSON-style numbers, commas, no spaces
# A layer's name in a path.  The pattern is the document's; the route checks the name itself, so
# that a bad one gets the "Invalid layer name" problem rather than a generic one.
LayerName = Annotated[
    str,
    Path(
        description="lower-case letters, digits, '_' and '-', starting with a letter or digit",
        json_schema_extra={"pattern": LAYER_NAME_PATTERN},
    ),
]


class LayerRef(BaseModel):
    """A stored obstacle layer, by name; only its features near the route are used."""

    model_config = ConfigDict(extra="forbid")
    layer: str = Field(pattern=LAYER_NAME_PATTERN, description="the layer's name")
    version: str | None = Field(None, description="answer 409 unless the layer is at this version")


CrsIn = (
    Annotated[
        str,
        Field(
            min_length=1,
            max_length=MAX_CRS_CHARS,
            pattern=r"\S",
            description="the CRS of every coordinate in the request and its answer: an authority code "
            "('EPSG:32633'), a PROJ string, WKT or PROJJSON; absent or null, WGS 84 lon/lat",
        ),
    ]
    | None
)


class LegacyCrsName(BaseModel):
    name: str = Field(min_length=1, max_length=MAX_CRS_CHARS, pattern=r"\S")


class LegacyCrs(BaseModel):
    """The GeoJSON 2008 ``crs`` member: ``{"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3067"}}``."""

    type: Literal["name"]
    properties: LegacyCrsName


Obstacles = (
    Geometry
    | LayerRef
    | Annotated[list[Geometry | LayerRef], Field(min_length=1, max_length=MAX_ITEMS, description="up to 16")]
)


class TightenRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    type: Any = Field(None, description="ignored: a body written as a GeoJSON object may keep it")
    route: RouteIn
    obstacles: Obstacles = Field(
        description='any GeoJSON (points, lines and polygons), a stored layer {"layer": name}, '
        "or a list of up to 16 of either"
    )
    crs: CrsIn | LegacyCrs = LONLAT_CRS
    options: TightenOptions | None = None


class SmoothRequest(TightenRequest):
    options: SmoothOptions | None = None


class HullRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    type: Any = Field(None, description="ignored: a body written as a GeoJSON object may keep it")
    points: Geometry = Field(description="any GeoJSON; every vertex counts")
    crs: CrsIn | LegacyCrs = LONLAT_CRS
    options: HullOptions | None = None


class ProblemError(BaseModel):
    pointer: str | None = Field(None, description="JSON pointer (RFC 6901) into the request body")
    parameter: str | None = Field(None, description="the path or query parameter at fault")
    message: str
    at: dict[str, Any] | None = Field(
        None,
        description="where it happens, as a GeoJSON Point in `crs`: the crossing, the end inside a "
        "polygon, the touching point or the narrow gap",
    )
    crs: str | None = Field(None, description="the CRS of `at`: the request's own")


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str
    title: str
    status: int
    detail: str
    errors: list[ProblemError] | None = None


# -- responses (documentation and conformance tests; the pipeline builds dicts) --

Position = list[float]


class LineStringOut(BaseModel):
    type: Literal["LineString"]
    coordinates: list[Position] = Field(min_length=2)


class MultiLineStringOut(BaseModel):
    """A route cut at the antimeridian (RFC 7946 3.1.9)."""

    type: Literal["MultiLineString"]
    coordinates: list[list[Position]] = Field(min_length=2)


class PolygonOut(BaseModel):
    type: Literal["Polygon"]
    coordinates: list[list[Position]] = Field(min_length=1, max_length=1)


class MultiPolygonOut(BaseModel):
    """A hull cut at the antimeridian (RFC 7946 3.1.9)."""

    type: Literal["MultiPolygon"]
    coordinates: list[list[list[Position]]] = Field(min_length=2)


class ProcessorsOut(BaseModel):
    initial: int
    final: int
    inserted: int
    deleted: int


class SnapshotOut(BaseModel):
    sweep: int
    coordinates: list[Position]


class _Diagnostics(BaseModel):
    sweeps: int
    converged: bool
    stop_reason: Literal["converged", "max_sweeps", "deadline"]
    processors: ProcessorsOut
    length_history_m: list[float] = Field(
        description="ground length in metres (geodesic on WGS 84) after each sweep; entry 0 is the input"
    )
    elapsed_ms: dict[str, float] = Field(
        description="read (the body, a solve slot and the hand-over to a worker thread), parse, project, "
        "solve, draw (the answer as GeoJSON, with its points along the geodesics; tighten and smooth), "
        "serialise and total"
    )
    crs: str
    working_crs: str = Field(description="the metric plane the request was solved in")
    working_crs_reason: str = Field(description="why that plane: the request CRS's scale error over the data")
    warnings: list[str]
    snapshots: list[SnapshotOut] | None = Field(None, description="when options.snapshots asks")


class LayerFetch(BaseModel):
    name: str
    version: str
    store: Literal["geopackage", "postgis"]
    features_fetched: int = Field(description="features that meet the route's grown hull")
    fetch_ms: float
    tiles: int = Field(description="cache tiles the grown hull covers")
    tiles_cached: int = Field(description="of those, found in this worker's cache")


class DetourFeature(BaseModel):
    pointer: str = Field(description="JSON pointer to the feature, e.g. /obstacles/features/3")
    name: str = Field(description="the feature as messages name it, with its id and layer")


class Detour(BaseModel):
    features: list[DetourFeature] = Field(description="the features gone round together (they overlap)")
    at: dict[str, Any] = Field(description="a GeoJSON Point: where the route first entered them")
    crs: str = Field(description="the CRS of at: the request's")
    inside_m: float = Field(description="ground length of the route's pieces inside them, as sent")
    around_m: float = Field(description="ground length of the ways round that replaced those pieces")
    added_m: float = Field(description="around_m - inside_m, before the tightening shortened it again")


class Piece(BaseModel):
    working_crs: str = Field(description="the gnomonic plane centred on the piece")
    length_m: float
    sweeps: int
    stop_reason: str
    obstacle_points: int
    optimality_gap: float | None = Field(
        None, description="with options.verify: against the exact path of the piece's class, its ends held"
    )
    homotopy_verified: bool | None = Field(None, description="with options.verify")


class PathDiagnostics(_Diagnostics):
    obstacle_points: int = Field(
        description="distinct point obstacles the solver saw: the vertices of the obstacle lines and "
        "polygons (or of the shapes grown by the clearance) and the point features"
    )
    layers: list[LayerFetch] | None = Field(None, description="what came from each stored layer")
    sample_spacing_m: float | None = Field(
        None,
        deprecated=True,
        description="always null, and to be removed: obstacles are no longer sampled",
    )
    optimality_gap: float | None = Field(None, description="length / exact - 1, with options.verify")
    homotopy_verified: bool | None = Field(None, description="with options.verify")
    detours: list[Detour] | None = Field(
        None, description='with options.on_crossing "detour", when the route crossed obstacles'
    )
    pieces: list[Piece] | None = Field(
        None,
        description="a route reaching beyond one gnomonic plane is tightened in pieces, each in its own "
        "plane, the cuts moved over passes until every piece is taut and the way through every cut "
        "straight: the pieces of the last pass",
    )
    passes: int | None = Field(None, description="with pieces: how many passes that took")


class HullDiagnostics(_Diagnostics):
    vertices: int
    input_points: int


class PathProperties(BaseModel):
    length_m: float = Field(
        description="ground length of the returned path in metres: the geodesic length on the WGS 84 "
        "ellipsoid of the polyline through its vertices, whatever the request's CRS"
    )
    input_length_m: float = Field(description="ground length of the request's route, as length_m")
    diagnostics: PathDiagnostics


class HullProperties(BaseModel):
    area_m2: float = Field(
        description="geodesic area of the hull on the WGS 84 ellipsoid, square metres on the ground"
    )
    perimeter_m: float = Field(description="geodesic perimeter of the hull on WGS 84, metres on the ground")
    diagnostics: HullDiagnostics


class PathFeature(BaseModel):
    type: Literal["Feature"]
    geometry: LineStringOut | MultiLineStringOut = Field(discriminator="type")
    properties: PathProperties


class HullFeature(BaseModel):
    type: Literal["Feature"]
    geometry: PolygonOut | MultiPolygonOut = Field(discriminator="type")
    properties: HullProperties


class Health(BaseModel):
    status: Literal["ok"]


class LayerStore(BaseModel):
    store: Literal["geopackage", "postgis"]
    ok: bool
    detail: str | None = None


class Ready(BaseModel):
    status: Literal["ready", "degraded"] = Field(
        description="degraded: the layer store is unreachable; requests with inline obstacles are served"
    )
    ston_core: str
    layers: LayerStore


EXAMPLE_TIGHTEN: dict[str, Any] = {
    "route": {
        "type": "LineString",
        "coordinates": [[13.3880, 52.5160], [13.3905, 52.5185], [13.3930, 52.5160]],
    },
    "obstacles": {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [13.3905, 52.5170]},
            },
            {
                "type": "Feature",
                "properties": {},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [
                        [
                            [13.3890, 52.5162],
                            [13.3896, 52.5162],
                            [13.3896, 52.5166],
                            [13.3890, 52.5166],
                            [13.3890, 52.5162],
                        ]
                    ],
                },
            },
        ],
    },
    "crs": "EPSG:4326",
    "options": {"snapshots": [1]},
}
EXAMPLE_SMOOTH: dict[str, Any] = {**EXAMPLE_TIGHTEN, "options": {"clearance_m": 5.0, "epsilon": 0.001}}
EXAMPLE_HULL: dict[str, Any] = {
    "points": {
        "type": "MultiPoint",
        "coordinates": [[13.38, 52.51], [13.40, 52.51], [13.39, 52.52], [13.39, 52.515], [13.40, 52.53]],
    },
    "crs": "EPSG:4326",
}


class LayerBody(BaseModel):
    """A GeoJSON FeatureCollection of points, lines and polygons, in any CRS
    (``crs`` as on requests, or the GeoJSON 2008 member)."""

    model_config = ConfigDict(extra="allow")
    type: Literal["FeatureCollection"]
    features: list[dict[str, Any]]
    crs: CrsIn | LegacyCrs = None


class Layer(BaseModel):
    """A stored layer's metadata."""

    name: str
    version: str = Field(description="a hash of the stored features; also the ETag")
    features: int
    vertices: int
    geometry_types: dict[str, int]
    bbox: list[float] = Field(description="min lon, min lat, max lon, max lat (WGS 84)")
    created: str = Field(description="when this version was stored, ISO 8601 UTC")
    repairs: dict[str, Any] = Field(description="made_valid, duplicates_merged, empty_dropped, and which")
    store: Literal["geopackage", "postgis"]
    attribution: str = Field(
        "", description="the data's credit line, plain text, as PUT's attribution gave it; empty when none"
    )


class RouteFeatures(BaseModel):
    model_config = ConfigDict(extra="allow")
    type: Literal["FeatureCollection"]
    features: list[Any] = Field(
        min_length=1,
        description="LineString features, each answered in its place (one that is not a route gets a "
        "problem there, and the rest are solved); each one's id and properties come back with its answer, and "
        "properties.ston_options overrides the batch's options for it",
    )


class TightenBatch(BaseModel):
    model_config = ConfigDict(extra="forbid")

    routes: RouteFeatures
    obstacles: Obstacles = Field(
        description="as on /v1/tighten: inline GeoJSON, a stored layer, or a list of either"
    )
    crs: CrsIn | LegacyCrs = LONLAT_CRS
    options: TightenOptions | None = None
    deadline_ms: int | None = Field(
        None,
        ge=1,
        le=MAX_DEADLINE_MS,
        description="for the whole batch: by default STON_DEFAULT_BATCH_DEADLINE_MS, at most "
        "STON_MAX_BATCH_DEADLINE_MS; routes not started by then are answered as skipped, and each route's "
        "own deadline ends with the batch's",
    )


class SmoothBatch(TightenBatch):
    options: SmoothOptions | None = None


class PlanFeatures(RouteFeatures):
    features: list[Any] = Field(
        min_length=1,
        description="LineString or MultiPoint features, each answered in its place as on the tighten "
        "batch: each one's first position is from, its last is to; "
        "its id and properties come back with its answer, and properties.ston_options overrides the "
        "batch's options (alternatives, clearance_m, ...) for it",
    )


class PlanBatch(TightenBatch):
    routes: PlanFeatures
    options: RouteOptions | None = None


class BatchSummary(BaseModel):
    routes: int
    solved: int
    failed: int
    skipped: int
    elapsed_ms: float
    failures: list[dict[str, Any]] = Field(description="the first 100: index, id, status, title, detail")
    skipped_indices: list[int]


class BatchAnswer(BaseModel):
    type: Literal["FeatureCollection"]
    features: list[dict[str, Any]] = Field(
        description="per route: the single answer's geometry and properties, or geometry null and "
        "properties.problem (RFC 9457)"
    )
    summary: BatchSummary


PointPosition = Annotated[list[float], Field(min_length=2, max_length=3)]


class PointGeometry(_GeoJSON):
    type: Literal["Point"]
    coordinates: PointPosition


class PointFeature(_FeatureIn):
    """A Feature of one Point, as a map client's marker gives it (Leaflet's ``toGeoJSON()``)."""

    geometry: PointGeometry


class RouteRequest(BaseModel):
    """Two points and the obstacles between them; the path is planned, not given."""

    model_config = ConfigDict(populate_by_name=True, extra="forbid")

    from_: PointPosition | PointGeometry | PointFeature = Field(
        alias="from", description="the start: [x, y] in crs, or a GeoJSON Point, or a Feature holding one"
    )
    to: PointPosition | PointGeometry | PointFeature = Field(
        description="the goal: [x, y] in crs, or a GeoJSON Point, or a Feature holding one"
    )
    obstacles: Obstacles = Field(description="GeoJSON, a layer reference {layer: name}, or a list of them")
    crs: CrsIn | LegacyCrs = None
    options: RouteOptions | None = None


class RoutePlanner(BaseModel):
    by: Literal["mesh", "corridors"] = Field(
        description="mesh: searched on the stored layer's navigation mesh, built once per layer version, "
        "or on that of inline obstacles a recent request sent as they are; "
        "corridors: the free space of ellipses round the two points triangulated for this request"
    )
    mesh: str = Field(
        description="the layer's mesh, or the inline obstacles': ready, building (corridors answer "
        "meanwhile), not built (inline obstacles sent once, say), not meshed (and why), or not used (and why)"
    )


class RouteDiagnostics(BaseModel):
    alternatives_asked: int
    found: int
    proven: bool = Field(
        description="the shortest path is proven: on a layer's mesh always (it holds the whole layer), "
        "in a corridor when it is proven big enough (no path leaving it is shorter)"
    )
    exit_bound_m: float | None = Field(
        description="no path that leaves the corridor is shorter than this (plane metres); null on a mesh"
    )
    corridor_reach_m: float | None = Field(
        description="the corridor is the ellipse of the points whose ways from and to add up to this; "
        "null on a mesh"
    )
    corridors: int = Field(description="searched, the last of them answered in (0 on a layer's mesh)")
    planner: RoutePlanner
    triangles: int = Field(description="of the mesh or the corridor's constrained triangulation")
    prefixes_expanded: int
    channels_considered: int
    search_exhausted: bool
    rule: str = Field(description="what makes an alternative distinct")
    crs: str
    working_crs: str
    warnings: list[str]
    elapsed_ms: dict[str, float]


class RouteProperties(BaseModel):
    length_m: float = Field(description="ground length in metres, on the WGS 84 ellipsoid")
    bends: list[int] = Field(description="indices of the path's bends among its positions")
    rank: int = Field(description="1 for the shortest")
    longer_than_best_m: float
    ratio_to_best: float
    shared_with_shorter: float | None = Field(
        None, description="an alternative's share of its length within reach of a shorter path"
    )
    diagnostics: PathDiagnostics = Field(
        description="as /v1/tighten gives them, for this path's tightening; the paths are tightened together "
        "in one run of the core (ston_core.tighten_many), so elapsed_ms.tighten is that run's, the same in "
        "each, and elapsed_ms.draw this path's own"
    )


class RouteFeature(BaseModel):
    type: Literal["Feature"]
    geometry: LineStringOut | MultiLineStringOut = Field(discriminator="type")
    properties: RouteProperties


class RouteAnswer(BaseModel):
    type: Literal["FeatureCollection"]
    features: list[RouteFeature] = Field(
        description="shortest first; each the shortest path of its homotopy class"
    )
    diagnostics: RouteDiagnostics


EXAMPLE_ROUTE: dict[str, Any] = {
    "from": [13.3880, 52.5160],
    "to": [13.3930, 52.5185],
    "obstacles": {
        "type": "Polygon",
        "coordinates": [
            [
                [13.3895, 52.5165],
                [13.3915, 52.5165],
                [13.3915, 52.5180],
                [13.3895, 52.5180],
                [13.3895, 52.5165],
            ]
        ],
    },
    "options": {"alternatives": 2, "verify": True},
}
