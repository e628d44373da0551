"""``POST /v1/route``: the shortest path between two points, and alternatives in other homotopy classes.

The stages are tighten's with a search in front:

1. *parse*: the two points, the obstacles of a corridor around them (an
   ellipse with the two points as its foci, drawn on the ground a little
   grown and fetched as any route's obstacles are, from inline GeoJSON or
   stored layers), the options;
2. *project*: all of it in the working plane on the ground;
3. *search*: the corridor's free space triangulated and its channels
   searched best first (:mod:`ston_plan`) for the shortest one and
   up to ``alternatives - 1`` others;
4. *tighten*: each channel's guide route (inside the channel, a few vertices
   a bend, close to its funnel: :class:`ston_plan.Channel`), made taut by
   the STON core among the obstacles' vertices, all the paths in one run
   (:func:`service.pipeline.solve.paths`),
   and each checked as ``/v1/tighten`` checks its answers; ``verify``
   compares each with the exact shortest path of its homotopy class.

The corridor is proven big enough when the longest path answered is no
longer than :func:`ston_plan.exit_bound` (no path that leaves it
can be shorter).  The first is small, :data:`REACH` times the two points'
distance and :data:`REACH_M` more (most ways through a street grid are
within 15% of the straight one).  When the proof fails, the longest path
found is a real way between the two points, so no shorter one reaches
farther than it: the next corridor is made just big enough to prove that,
and holds the proof.  A corridor that walls the two points apart, or holds
fewer alternatives than asked for while a path up to
:data:`~ston_plan.RULE.max_stretch` times the best could still lie
outside it, grows :data:`GROWTH` times, up to :data:`MAX_REACH` times the
distance.  Only the corridor that holds the proof is tightened in;
``diagnostics.proven`` says whether it held, ``diagnostics.corridors`` how
many corridors were searched.
"""

from __future__ import annotations

import enum
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import orjson
import shapely
import shapely.ops
from numpy.typing import NDArray
from pyproj import CRS, Geod

import ston_plan

from ..errors import Deadline
from ..geo import geojson, mistakes, obstacles, plane
from ..geo.clearance import by_feature, open_ends, originals
from ..geo.projection import from_lonlat, gnomonic_stretch, to_lonlat
from ..geo.repair import REQUEST_CROSSINGS, Budget
from ..layers import Layers
from ..layers.meshes import INLINE, LayerMesh
from ..layers.model import NAME as LAYER_NAME
from ..problems import CANCELLED, Problem, invalid, problem
from ..units import EARTH_MEAN_RADIUS_M, M_PER_DEG_LAT, M_PER_DEG_LON
from . import output, parse, refs, request, solve
from .call import Call
from .clock import TimeBudget
from .local import Local
from .options import RouteOptions, whole

_GEOD = Geod(ellps="WGS84")
# The corridor's reach (the sum of the ways from the two points to its edge): first REACH times
# their distance and REACH_M more; grown GROWTH times when it walls them apart or holds too few
# alternatives, up to MAX_REACH times their distance and MAX_REACH_M more.
REACH, REACH_M = 1.15, 20.0
GROWTH = 1.6
MAX_REACH, MAX_REACH_M = 5.0, 100.0


def _point(v: Any, ptr: str) -> tuple[list[float], bool]:
    """``from`` or ``to`` (``v``, at ``ptr``): a position, a GeoJSON Point, or a Feature holding one
    (as a map client's marker gives it), in the request's crs; and whether it carried an elevation."""
    if isinstance(v, dict) and v.get("type") == "Feature":
        geojson.check_feature(v, ptr)
        v, ptr = v.get("geometry"), f"{ptr}/geometry"
    if isinstance(v, dict):
        if v.get("type") != "Point":
            raise invalid(f"{ptr}/type", "must be Point: from and to are points")
        v, ptr = v.get("coordinates"), f"{ptr}/coordinates"
    if not (
        isinstance(v, list)
        and len(v) in (2, 3)
        and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)
    ):
        raise invalid(
            ptr, "must be a position [x, y] in the request's crs (or a GeoJSON Point, or a Feature of one)"
        )
    return [float(v[0]), float(v[1])], len(v) == 3


def _said_of_ends(answer: dict[str, Any], raised: list[str]) -> None:
    """The warning that ``raised`` (from, to, or both) carried an elevation the answer drops, on the
    answer and on each of its paths."""
    if not raised:
        return
    said = mistakes.elevation_dropped(raised)
    for d in (answer["diagnostics"], *(f["properties"]["diagnostics"] for f in answer["features"])):
        d["warnings"] = [said, *d["warnings"]]


ALTERNATIVE_KEYS = ("rank", "length_m", "longer_than_best_m", "ratio_to_best", "shared_with_shorter")


@dataclass(frozen=True)
class Ends:
    """A plan's request, read: from and to in its CRS and in lon/lat, its obstacles as sent (each
    corridor takes its own of them), its options, and where from, to and the request itself sit
    in the body (a batch item's are in its route feature)."""

    a: list[float]
    b: list[float]
    ll: NDArray[np.float64]  # from and to in lon/lat
    crs: CRS  # parsed once
    obstacles: Any  # the obstacles member as sent
    options: Any  # the options as sent, less ``alternatives``
    opts: RouteOptions
    k: int  # the paths asked for
    at: tuple[str, str] = ("/from", "/to")
    whole_at: str = ""  # the request's own pointer, for what is said of the corridor round the two
    option_at: Callable[[str], str] = parse.at_options  # where each option sits in the body

    def pointer(self, end: str) -> str:
        return self.at[0] if end == "from" else self.at[1]


def batch_item(item: parse.Item, call: Call) -> dict[str, Any]:
    """One item of ``POST /v1/route/batch``: its route feature's first and last positions are
    from and to; the answer is the shortest path as a Feature, the alternatives in its
    ``properties.alternatives``.  A problem points into the item (``item.ptr``)."""
    ptr = item.ptr
    feature = item.route
    geom = (
        feature.get("geometry") if isinstance(feature, dict) and feature.get("type") == "Feature" else feature
    )
    coords = geom.get("coordinates") if isinstance(geom, dict) else None
    at = f"{ptr}/geometry" if isinstance(geom, dict) and geom is not feature else ptr
    kind = geom.get("type") if isinstance(geom, dict) else None
    if kind not in ("LineString", "MultiPoint", "MultiLineString"):
        raise invalid(
            f"{at}/type" if isinstance(geom, dict) else ptr,
            "must be a LineString, MultiLineString or MultiPoint (or a Feature holding one): "
            "its first position is from, its last is to",
        )
    # Where from and to sit in the coordinates: a MultiLineString's (a GPS track's segments)
    # are the first of its first part and the last of its last.
    first: tuple[int, ...] = (0,)
    last: tuple[int, ...] = ()
    if isinstance(coords, list) and kind == "MultiLineString":
        for k, part in enumerate(coords):
            if not isinstance(part, list) or not part:
                raise invalid(f"{at}/coordinates/{k}", "must be a line of positions")
        if coords:
            first, last = (0, 0), (len(coords) - 1, len(coords[-1]) - 1)
            coords = [p for part in coords for p in part]
    if not isinstance(coords, list) or len(coords) < 2:
        raise invalid(
            f"{at}/coordinates", "must hold at least 2 positions: the first is from, the last is to"
        )
    last = last or (len(coords) - 1,)
    start, goal = (f"{at}/coordinates/" + "/".join(map(str, e)) for e in (first, last))
    fc = _plan(
        item.obstacles,
        item.options,
        item.checked_crs,
        _point(coords[0], start),
        _point(coords[-1], goal),
        (start, goal),
        at,
        item.option_at,
        call,
    )
    best = fc["features"][0]
    props = best["properties"]
    if len(fc["features"]) > 1:
        props["alternatives"] = [
            {
                "geometry": f["geometry"],
                **{k: f["properties"][k] for k in ALTERNATIVE_KEYS if k in f["properties"]},
            }
            for f in fc["features"][1:]
        ]
    props["diagnostics"]["planning"] = fc["diagnostics"]
    return best


def route(doc: Any, call: Call) -> dict[str, Any]:
    """The paths, shortest first, as a FeatureCollection."""
    if not isinstance(doc, dict):
        raise invalid("", "the body must be a JSON object")
    extra = sorted(set(doc) - {"from", "to", "obstacles", "crs", "options"})
    if extra:
        raise invalid(
            f"/{extra[0]}", "is not a member of a route request (from, to, obstacles, crs, options)"
        )
    for key in ("from", "to", "obstacles"):
        if key not in doc:
            raise invalid(f"/{key}", "is required")
    return _plan(
        doc["obstacles"],
        doc.get("options"),
        lambda: request.crs(doc, ("obstacles",)),
        _point(doc["from"], "/from"),
        _point(doc["to"], "/to"),
        ("/from", "/to"),
        "",
        parse.at_options,
        call,
    )


def _plan(
    obstacles: Any,
    options: Any,
    crs_of: Callable[[], CRS],
    start: tuple[list[float], bool],
    goal: tuple[list[float], bool],
    at: tuple[str, str],
    whole_at: str,
    option_at: Callable[[str], str],
    call: Call,
) -> dict[str, Any]:
    """The plan between ``start`` and ``goal`` (each a position, and whether it carried an
    elevation), which sit in the body at ``at``, in a request at ``whole_at`` (a batch's item), among
    ``obstacles`` with ``options``, in the CRS ``crs_of()`` gives once they are read."""
    (a, a_z), (b, b_z) = start, goal
    raised = [key for key, z in (("from", a_z), ("to", b_z)) if z]
    if a == b:
        raise invalid(at[1], "is the same point as from")
    options = dict(options or {}) if isinstance(options, dict) else options
    k = 1
    if isinstance(options, dict):
        k = whole(options.pop("alternatives", 1))  # 2.0 is the integer 2, as the document counts it
        if not (isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= 5):
            raise invalid(option_at("alternatives"), "must be a whole number from 1 to 5")
    t0 = time.monotonic()
    # One budget for the whole plan, from here: every corridor tried, with its parse and its
    # triangulation, spends from it (the options are checked in full where they are parsed).
    ms = whole(options.get("deadline_ms")) if isinstance(options, dict) else None
    ms = ms if type(ms) is int and ms >= 1 else None
    st = call.settings
    within = TimeBudget.asked(ms, st.default_deadline_ms, st.max_deadline_ms, call.within, call.clock.since)
    call = replace(call, within=within)
    crs = crs_of()
    ends_ll = to_lonlat(crs, np.array([a, b], dtype=float), lambda i: at[i])
    opts = request.options(RouteOptions, options)
    ends = Ends(a, b, ends_ll, crs, obstacles, options, opts, k, at, whole_at, option_at)
    dist_m = float(_GEOD.inv(*ends_ll[0], *ends_ll[1])[2])
    reach_m = REACH * dist_m + REACH_M
    most_m = MAX_REACH * dist_m + MAX_REACH_M
    lm, why = _layer_mesh(ends, call)
    if lm is not None:
        # Inline obstacles sent before: parsed then, and taken as they are (a batch's are parsed already).
        if lm.parsed is not None and call.shared is None:
            call = replace(call, shared=dict(lm.parsed))
        answer = _on_mesh(ends, lm, call)
        if answer is not None:
            _said_of_ends(answer, raised)
            answer["diagnostics"]["planner"] = {"by": "mesh", "mesh": why}
            answer["diagnostics"]["corridors"] = 0
            answer["diagnostics"]["elapsed_ms"] = {"total": round((time.monotonic() - t0) * 1e3, 3)}
            return answer
        why = "ready, but the mesh's paths did not hold (an end off its free ground, or the layer replaced)"
    corridors = 0
    if call.shared is None:  # the inline obstacles are parsed once, for every corridor searched
        call = replace(call, shared={})
    while True:
        corridors += 1
        last = reach_m >= most_m
        reach = min(reach_m, most_m)
        got = _attempt(ends, _ellipse_in_request(crs, ends_ll, reach), reach, call, last=last, check=True)
        if got is UNCOVERED:
            got = _attempt(ends, _box_in_request(crs, ends_ll, reach), reach, call, last=last)
        if isinstance(got, dict):
            answer = got
            break
        if got is WALLED:
            if last:
                raise problem(
                    "No path",
                    "no path joins from and to: the obstacles wall one of them off within the "
                    "largest corridor searched",
                )
            reach_m *= GROWTH
        else:
            assert isinstance(got, Grow)
            reach_m = max(got.reach_m, reach_m * (GROWTH if got.for_alternatives else 1.0))
    _said_of_ends(answer, raised)
    answer["diagnostics"]["corridors"] = corridors
    answer["diagnostics"]["planner"] = {"by": "corridors", "mesh": why}
    answer["diagnostics"]["elapsed_ms"] = {"total": round((time.monotonic() - t0) * 1e3, 3)}
    return answer


def _layer_mesh(ends: Ends, call: Call) -> tuple[LayerMesh | None, str]:
    """The mesh of the one stored layer the request plans through, or of its inline obstacles
    when a recent request sent them too (:meth:`Meshes.recent`), when it is ready; else None,
    and why not (for ``diagnostics.planner.mesh``).  A mesh is of the obstacles as they are: a
    plan with a clearance, or through stored layers with inline obstacles or several layers,
    takes its corridors."""
    ref, options = ends.obstacles, ends.options
    if isinstance(ref, list) and len(ref) == 1:
        ref = ref[0]
    if call.layers is None:
        return None, "not used: no meshes are kept here"
    clearance = options.get("clearance_m", 0) if isinstance(options, dict) else 0
    if not isinstance(clearance, (int, float)) or clearance != 0:
        return None, "not used: a mesh is of the obstacles without a clearance"
    items = ref if isinstance(ref, list) else [ref]
    if not any(refs.is_reference(item) for item in items):
        return _recent(ends.obstacles, ends.crs, call.layers)
    if not refs.is_reference(ref) or set(ref) - {"layer", "version"}:
        return None, "not used: the obstacles are not one stored layer"
    name = ref.get("layer")
    if not isinstance(name, str) or not LAYER_NAME.fullmatch(name):
        return None, "not used: no such layer"
    meta = call.layers.current(name)
    if meta is None or ref.get("version") not in (None, meta.version):
        return None, "not used: no such layer version"
    lm = call.layers.meshes.get(meta)
    return lm, "ready" if lm is not None else call.layers.meshes.state(meta)


RECENT = "ready: of the same inline obstacles as a recent request"


def _recent(value: Any, crs: CRS, layers: Layers) -> tuple[LayerMesh | None, str]:
    """The mesh of the inline obstacles ``value`` (in ``crs``), kept when a recent request sent the
    same ones (the same JSON values, in the same order, in the same CRS)."""
    if layers.recent.max_bytes == 0:
        return None, "not used: inline obstacles are not meshed here (STON_RECENT_MESH_BYTES is 0)"
    try:
        digest = hashlib.blake2b(orjson.dumps([crs.srs, value]), digest_size=16).hexdigest()
    except (TypeError, orjson.JSONEncodeError):  # not JSON's values (a caller's own objects)
        return None, "not used: the obstacles are not JSON"

    def shapes() -> tuple[NDArray[np.object_], dict[str, Local]]:
        parsed = {
            p: Local(geojson.layer(item, p), crs)
            for item, p in zip(*refs.items(value, "/obstacles"), strict=True)
        }
        parts = [local.shapes() for local in parsed.values()]
        return (np.concatenate(parts) if parts else np.empty(0, dtype=object)), parsed

    lm = layers.recent.recent(digest, shapes)
    return lm, RECENT if lm is not None else layers.recent.state_of((INLINE, digest))


# A plan on a mesh gives way to its corridors when the tightening finds a guide on an obstacle (its
# plane's lines bent a hair in the request's) or the layer replaced since the mesh's version.
GIVE_WAY = (
    "Route crosses an obstacle",
    "Route touches an obstacle",
    "Layer version conflict",
    "Layer changed",
)


def _on_mesh(ends: Ends, lm: LayerMesh, call: Call) -> dict[str, Any] | None:
    """The answer planned on the layer's mesh: its channels searched, then only the obstacles along
    the paths found fetched (at the mesh's version) and the paths tightened among them as in a
    corridor.  None when an end lies off the mesh's free ground, or the paths found do not hold
    (see :data:`GIVE_WAY`): the corridors then answer, or say what is wrong."""
    budget = request.budget(ends.opts, call.settings, call.within)
    ends_ll = ends.ll

    def stop() -> bool:
        return budget.expired() or (call.stop is not None and call.stop())

    s, g = lm.forward(ends_ll)
    try:
        search = ston_plan.channels(lm.mesh, s, g, ends.k, stop=stop, graph=lm.graph)
    except ston_plan.OffMesh:
        return None
    if search.stopped and call.stop is not None and call.stop():
        raise CANCELLED
    if not search.found:
        _none_found(search, budget.ms)
        t0, t1 = lm.mesh.locate(s), lm.mesh.locate(g)
        assert t0 is not None and t1 is not None  # the search found both
        start_in, goal_in = ston_plan.walled_in(lm.mesh, t0, t1)
        end = "from" if start_in else "to" if goal_in else "one of them"
        whose = "the obstacles" if lm.name == INLINE else f"the obstacles of layer {lm.name!r}"
        raise problem(
            "No path",
            f"no path joins from and to: {whose} wall {end} in "
            "(a courtyard, or a yard closed by touching buildings)",
        )
    call.clock.lap("search")
    guides_ll = [lm.lonlat(ch.guide) for ch in search.found]
    for gl in guides_ll:
        gl[0], gl[-1] = ends_ll[0], ends_ll[1]
    # The sleeves' lines: each guide and its funnel, in pieces short enough that a straight piece in
    # lon/lat keeps within a few centimetres of the plane's (a geodesic).
    lines = [
        lm.lonlat(shapely.get_coordinates(shapely.segmentize(shapely.LineString(xy), SLEEVE_STEP_M)))
        for ch in search.found
        for xy in (ch.guide, ch.path)
    ]
    planned = _Planned(search, guides_ll, [from_lonlat(ends.crs, gl) for gl in guides_ll], lines)
    ring = np.vstack(planned.guides_xy).tolist()
    # A layer's obstacles are fetched at the mesh's version; inline ones are the request's own.
    versions = None if lm.name == INLINE else {lm.name: lm.version}
    try:
        got = _attempt(
            ends, ring, 0.0, replace(call, within=budget), last=True, planned=planned, versions=versions
        )
        assert isinstance(got, dict)  # planned: the search is done, the corridor never grows
        return got
    except Problem as p:
        if p.title in GIVE_WAY:
            return None
        raise


@dataclass(frozen=True)
class _Planned:
    """A search done on a layer's mesh, handed to the tightening: each path's guide in lon/lat and
    in the request's CRS, and the lines the obstacles are fetched round (:func:`_sleeves`)."""

    search: ston_plan.Search
    guides_ll: list[NDArray[np.float64]]
    guides_xy: list[NDArray[np.float64]]
    lines_ll: list[NDArray[np.float64]]


SLEEVE_M = 1.0  # the sleeves round a mesh's paths reach this much farther than their guides and funnels
SLEEVE_STEP_M = 500.0  # their lines' pieces, in the mesh's plane, are no longer than this


def _sleeves(lines_ll: list[NDArray[np.float64]]) -> Any:
    """The lon/lat area within :data:`SLEEVE_M` of each path's guide and of its funnel
    (``lines_ll``).  Every obstacle the tightening needs is in it: the guide and the funnel lie in
    the same channel, so no obstacle lies between them; the funnel is the shortest path of its
    homotopy class, and taut at every obstacle it touches, so among the obstacles round it, it is
    the shortest of its class too (a path taut at every obstacle it bends round is the only
    shortest one of its class), and the core made taut from the guide answers it.  A circle of
    so many metres is drawn as a circle of degrees of latitude or of longitude at the lines'
    farthest latitude, whichever is longer, and 5% more for the buffer's chords.  None (the
    guides' hull, as for any route) when a line crosses the antimeridian."""
    if any(float(np.ptp(ll[:, 0])) > 180 for ll in lines_ll):
        return None
    top = min(max(float(np.abs(ll[:, 1]).max()) for ll in lines_ll), 89.0)
    per_deg = min(M_PER_DEG_LAT, M_PER_DEG_LON * math.cos(math.radians(top)))
    # One buffer of all the lines together: a third of the time of a buffer each and their union.
    lines = shapely.multilinestrings([shapely.linestrings(ll) for ll in lines_ll])
    return shapely.buffer(lines, SLEEVE_M / per_deg * 1.05, quad_segs=4)


def _cut_short(search: ston_plan.Search, k: int, budget_ms: int, how: str) -> str:
    """The warning of a search the deadline stopped after it found some of the paths asked for."""
    n = len(search.found)
    return (
        f"the deadline of {budget_ms} ms passed during the search: {n} of the {k} paths asked for "
        f"{'was' if n == 1 else 'were'} found{how}"
    )


def _to_the_ends(p: Problem, last: int, ends: Ends) -> None:
    """A problem found in the corridor's route (never the user's: its first position is from,
    its ``last`` to, the rest the corridor round them) said of from, to, or the corridor."""
    far = p.title == "Coordinates cannot be projected"  # the corridor's reach, not a point's
    for e in p.errors:
        ptr = e["pointer"]
        if not ptr.startswith("/route/coordinates/"):
            if far:  # an obstacle the plane round the corridor must hold as well: still its reach
                e["message"] = (
                    "from and to, with the corridor searched round them, reach too far for one plane "
                    f"with the obstacles round them: {e['message']}; plan between nearer points"
                )
            continue
        k = ptr.removeprefix("/route/coordinates/").split("/")[0]
        e["pointer"] = ends.at[0] if k == "0" else ends.at[1] if k == str(last) else ends.whole_at
        if far:
            e["message"] = (
                "from and to, with the corridor searched round them, reach too far for one plane: "
                f"{'the corridor reaches a point where ' if e['pointer'] == ends.whole_at else ''}{e['message']}; "
                "plan between nearer points"
            )
    p.repoint(lambda ptr: ptr)


def _end_inside(
    pl: plane.Plane,
    outlines: obstacles.Outlines,
    end: str,
    at: str,
    point: NDArray[np.float64],
    clearance_m: float,
) -> Problem:
    """The 422 of an end on no free ground, naming the feature it lies in (or within the
    clearance of), in the request's terms."""
    reach = max(clearance_m * pl.w.stretch, 2 * ston_plan.POINT_WALL)
    here = shapely.Point(point)
    fid = None
    if outlines.tree is not None:
        near = outlines.tree.query(here, predicate="dwithin", distance=reach)
        if len(near):
            # The one it lies deepest in: a polygon holding it before one it is merely near.
            fid = int(outlines.fids[near[int(np.argmin(shapely.distance(outlines.geoms[near], here)))]])
    if fid is None:
        for fids, k in pl.layer.points:
            d = np.hypot(*(pl.xy[k] - point).T)
            if len(d) and float(d.min()) <= reach:
                fid = int(fids[int(np.argmin(d))])
                break
    how = "inside" if clearance_m <= 0 else "within clearance_m of"
    if fid is None:  # not found again: said without a name rather than not at all
        return invalid(at, f"lies {how} an obstacle: no path starts or ends there")
    name = pl.layer.describe(fid)
    message = f"lies {how} {name}: no path starts or ends there"
    return Problem(
        422,
        "Invalid request",
        f"{at}: {message}",
        errors=[
            {"pointer": at, "message": message},
            {"pointer": pl.layer.pointer(fid), "message": f"{end} lies here"},
        ],
    )


def _fewer(search: ston_plan.Search, k: int, n: int) -> str:
    """The warning of a plan that found fewer paths than asked for, and why."""
    found = f"{k} paths were asked for and {n} {'was' if n == 1 else 'were'} found"
    if search.exhausted:
        return (
            f"{found}: the search reached its limit of {search.expanded - 1} prefixes first; "
            "plan between nearer points for more"
        )
    return (
        f"{found}: every other way between from and to is more than {ston_plan.RULE.max_stretch:g} times "
        f"the best, or shares more than {ston_plan.RULE.max_shared:.0%} of its length with a shorter path"
    )


def _in_time(budget: TimeBudget, done: str) -> None:
    """503 once the plan's deadline has passed, between its stages."""
    if budget.expired():
        raise _past(budget, done)


def _past(budget: TimeBudget, done: str) -> Deadline:
    return Deadline(
        f"the deadline of {budget.ms} ms passed before the search began ({done}); send a longer "
        "options.deadline_ms, or plan between nearer points"
    )


def _none_found(search: ston_plan.Search, budget_ms: int) -> None:
    """Raise what a search that found no channel says, when it was stopped or ran out."""
    if search.stopped:
        raise Deadline(
            f"the deadline of {budget_ms} ms passed while the channels between from and to were "
            f"searched ({search.expanded} prefixes, none reaching to); send a longer options.deadline_ms"
        )
    if search.exhausted:
        raise problem(
            "Search too large",
            f"the search for a channel between from and to expanded its limit of {search.expanded - 1} "
            f"prefixes through {search.triangles} triangles without reaching to: the obstacles between "
            "them are too many for one plan; plan between nearer points",
        )


@dataclass(frozen=True)
class Grow:
    """A corridor that does not hold the answer: search one of at least ``reach_m`` (grown
    :data:`GROWTH` times ``for_alternatives``)."""

    reach_m: float
    for_alternatives: bool


class _Outcome(enum.Enum):
    WALLED = "no channel joins the two points within this corridor"
    UNCOVERED = "the obstacles were fetched for an area that does not hold the corridor in the plane"


WALLED, UNCOVERED = _Outcome.WALLED, _Outcome.UNCOVERED
Attempt = dict[str, Any] | Grow | _Outcome  # an answer, or why a corridor gave none


# A corridor proves a path of length L once its reach is L / cos(pi / sides)^2, which its polygon's
# chords bring its exit bound down to at worst (tests/plan/test_search.py), and a little more.
PROOF = (1 + 1e-3) / math.cos(math.pi / ston_plan.ELLIPSE_SIDES) ** 2


def _attempt(
    ends: Ends,
    ring: list[list[float]],
    reach_m: float,
    call: Call,
    *,
    last: bool,
    check: bool = False,
    planned: _Planned | None = None,
    versions: dict[str, str] | None = None,
) -> Attempt:
    """The answer within the corridor of reach ``reach_m`` on the ground, its obstacles fetched
    for the hull of ``ring`` (in the request's CRS); :class:`Grow` when it does not prove its
    paths the shortest (or holds too few alternatives) and is not the ``last``, :data:`WALLED`
    when no channel joins the two.  With ``check``, :data:`UNCOVERED` when that hull does not
    hold the corridor.  ``planned``: the search done already on a layer's mesh
    (:class:`_Planned`); the obstacles are then fetched for the sleeves round its guides
    (:func:`_sleeves`), ``ring`` only their points, each stored layer at ``versions``."""
    a, b, k, crs = ends.a, ends.b, ends.k, ends.crs
    # The corridor as a route: from the start round the ring to the goal.  It only chooses which
    # obstacles are fetched and centres the plane; it is never solved.
    route = geojson.Source(np.asarray([a, *ring, b], dtype=float), "/route/coordinates")
    try:
        parse.check_route(route, ends.opts, call.settings, ends.option_at)
        req = parse.path_record(
            ends.opts,
            crs,
            route,
            ends.obstacles,
            request.budget(ends.opts, call.settings, call.within),
            call.settings,
            layers=call.layers,
            shared=call.shared,
            stop=call.stop,
            area_ll=None if planned is None else _sleeves(planned.lines_ll),
            versions=versions,
            subject=mistakes.ENDS,
            option_at=ends.option_at,
        )
        call.clock.lap("parse")
        budget = req.budget if call.within is None else call.within  # the plan's, as it asked
        _in_time(budget, "the obstacles were read")
        pl = plane.place(req.crs, req.route, req.layer)
    except Problem as p:
        _to_the_ends(p, len(ring) + 1, ends)
        raise
    _in_time(budget, "the obstacles were placed in the plane")
    s, g = pl.route[0].copy(), pl.route[-1].copy()
    outlines, warnings = obstacles.features(pl.layer, pl.xy, Budget(REQUEST_CROSSINGS, call.stop))
    _in_time(budget, "the obstacles' outlines were made")
    warnings = [*req.warnings, *warnings]  # the likely mistakes in from and to come first
    if planned is not None:
        call.clock.lap("project")
        if planned.search.stopped:
            warnings = [*warnings, _cut_short(planned.search, k, budget.ms, " on the layer's mesh")]
        guides = [
            pl.w.forward(xy, ll=gl) for xy, gl in zip(planned.guides_xy, planned.guides_ll, strict=True)
        ]
        return _answer(ends, req, pl, outlines, planned.search, guides, list(warnings), call, math.inf, None)
    limit = call.settings.max_obstacle_vertices
    walls = _walls(pl, outlines, req.clearance_m, limit, np.array([s, g]), req.option_at("clearance_m"))
    focal = reach_m * pl.w.stretch
    cor = ston_plan.corridor(s, g, focal)
    if check and not refs.covers(req.reach_ll, pl.w.lonlat(shapely.get_coordinates(cor))):
        return UNCOVERED
    _in_time(budget, "the corridor's obstacles were read")
    free = ston_plan.free_space(cor, walls)
    _in_time(budget, "the corridor's free space was made")
    # The points the search starts and ends at: from and to, or where one lies a rounding error
    # inside a wall (on it, in the request's CRS), just off the wall on the free side.
    touch = obstacles.TOUCH_M * pl.w.stretch
    points = []
    for end, point in (("from", s), ("to", g)):
        at = shapely.Point(point)
        if shapely.covers(free, at):
            points.append(point)
            continue
        if not shapely.distance(free, at) <= touch:  # NaN: no free ground at all in the corridor
            raise _end_inside(pl, outlines, end, ends.pointer(end), point, req.clearance_m)
        near = np.array(shapely.ops.nearest_points(free, at)[0].coords[0])
        out = near - point
        points.append(near + out / max(float(np.hypot(*out)), 1e-300) * touch / 2)
    call.clock.lap("project")

    def stop() -> bool:
        return budget.expired() or (call.stop is not None and call.stop())

    try:
        search = ston_plan.channels(ston_plan.mesh(free, stop=stop), points[0], points[1], k, stop=stop)
    except ston_plan.OffMesh as e:
        raise invalid(ends.at[0] if e.end == "start" else ends.at[1], "lies on no free ground") from None
    except ston_plan.Stopped:
        if call.stop is not None and call.stop():
            raise CANCELLED from None
        raise _past(budget, "while the corridor's free space was triangulated") from None
    if search.stopped and call.stop is not None and call.stop():
        raise CANCELLED
    if not search.found:
        _none_found(search, budget.ms)
        return WALLED
    call.clock.lap("search")
    if search.stopped:
        warnings = [
            *warnings,
            _cut_short(search, k, budget.ms, ", and the corridor was not grown to prove them"),
        ]
    bound = ston_plan.exit_bound(s, g, cor)
    longest = max(ch.length for ch in search.found)
    if not last and not search.stopped:
        if longest > bound:  # the longest way found is a real one: a corridor that proves it
            return Grow(longest * PROOF / pl.w.stretch, False)
        room = bound >= ston_plan.RULE.max_stretch * search.found[0].length  # no alternative lies outside
        if len(search.found) < k and not room and not search.exhausted:
            return Grow(0.0, True)
    guides = [ch.guide.copy() for ch in search.found]
    for guide in guides:  # from and to themselves, where the search had to start beside them
        guide[0], guide[-1] = s, g
    return _answer(ends, req, pl, outlines, search, guides, warnings, call, bound, focal)


def _answer(
    ends: Ends,
    req: parse.PathRecord,
    pl: plane.Plane,
    outlines: obstacles.Outlines,
    search: ston_plan.Search,
    guides: list[NDArray[np.float64]],
    warnings: list[str],
    call: Call,
    bound: float,
    focal: float | None,
) -> dict[str, Any]:
    """The paths of ``search`` (each ``guides`` one, in the plane) made taut together and checked,
    as a FeatureCollection; ``bound`` the exit bound of the corridor searched (infinite on a
    layer's mesh, which holds every path), ``focal`` its reach in the plane (None on a mesh)."""
    longest = max(ch.length for ch in search.found)
    a, b, k = ends.a, ends.b, ends.k
    if len(guides) < k and not search.stopped:  # a deadline's shortfall is said by _cut_short
        warnings = [*warnings, _fewer(search, k, len(guides))]
    r = replace(req, warnings=list(warnings))
    for guide in guides:
        guide[0], guide[-1] = pl.route[0], pl.route[-1]
    t = time.perf_counter()
    solved = solve.paths(r, pl, guides, call.settings, call.stop, outlines)
    together = round((time.perf_counter() - t) * 1e3, 3)
    features = []
    for rank, (guide, one) in enumerate(zip(guides, solved, strict=True), start=1):
        t = time.perf_counter()
        guide_xy = pl.w.inverse(guide)
        guide_xy[0], guide_xy[-1] = a, b
        src = geojson.Source(np.asarray(guide_xy, dtype=float), "/route/coordinates")
        f = output.path_feature(
            replace(r, route=src), plane.Plane(pl.w, guide, pl.xy, pl.layer), one, call.settings
        )
        p = f["properties"]
        p.pop("input_length_m", None)  # the guide route's length says nothing to a user
        draw = round((time.perf_counter() - t) * 1e3, 3)
        p["diagnostics"]["elapsed_ms"] = {"tighten": together, "draw": draw}
        p["rank"] = rank
        if rank > 1:
            p["shared_with_shorter"] = round(search.shared[rank - 2], 4)
        features.append(f)
    call.clock.lap("tighten")
    features.sort(key=lambda f: f["properties"]["length_m"])
    best = features[0]["properties"]["length_m"]
    for rank, f in enumerate(features, start=1):
        f["properties"]["rank"] = rank
        f["properties"]["longer_than_best_m"] = f["properties"]["length_m"] - best
        f["properties"]["ratio_to_best"] = f["properties"]["length_m"] / best
    return {
        "type": "FeatureCollection",
        "features": features,
        "diagnostics": {
            "alternatives_asked": k,
            "found": len(features),
            "proven": longest <= bound,
            "exit_bound_m": bound / pl.w.stretch if math.isfinite(bound) else None,
            "corridor_reach_m": focal / pl.w.stretch if focal is not None else None,
            "triangles": search.triangles,
            "prefixes_expanded": search.expanded,
            "channels_considered": search.complete,
            "search_exhausted": search.exhausted,
            "rule": f"alternatives share at most {ston_plan.RULE.max_shared:.0%} of their length with a shorter one "
            f"and are at most {ston_plan.RULE.max_stretch:g} times the best",
            "crs": req.crs.srs,
            "working_crs": features[0]["properties"]["diagnostics"]["working_crs"],
            "warnings": warnings,
        },
    }


def _walls(
    pl: plane.Plane,
    outlines: obstacles.Outlines,
    clearance_m: float,
    limit: int,
    ends: NDArray[np.float64],
    at: str,
) -> list[Any]:
    """The walls of the free space: the obstacles as they are (points and lines as thin squares and
    strips), or with a clearance every obstacle grown by it, as the tightening grows them; where
    from or to (``ends``) lies within the clearance of a feature, the clearance gives way round
    it, as the tightening's does (:func:`~service.geo.clearance.open_ends`).  ``at``: where the
    clearance sits in the body."""
    if clearance_m <= 0:
        return [ston_plan.wall(geom) for _fid, geom in originals(pl.layer, pl.xy, outlines.pairs())]
    r = clearance_m * pl.w.stretch * (1 + 1e-6)  # as the solve grows them (solve._solver_shapes)
    grown = obstacles.grow(pl.layer, pl.xy, outlines, r, limit, at)  # first: it refuses too many vertices
    plain = by_feature(originals(pl.layer, pl.xy, outlines.pairs()))
    grown, _, _ = open_ends(grown, ends, r, pl.layer.describe, plain)  # the tightening says so
    return [geom for _fid, geom in grown]


# The ground's lengths are the plane's to a part in 1e4 and 2 m more (the flat ellipse drawn round
# the geodesic middle against the geodesic one, and the plane's scale within the bound it is given).
GROUND_SLACK, GROUND_SLACK_M = 1e-4, 2.0


def _ellipse_in_request(crs: CRS, ll: Any, reach_m: float) -> list[list[float]]:
    """The corners, in the request's CRS, of a polygon on the ground whose hull holds the corridor
    of reach ``reach_m`` the plane will draw for the two points (``ll``: both in lon/lat), for
    fetching the obstacles in it.

    The plane's lengths are never shorter than the ground's, and at most its stretch longer (the
    gnomonic's bound at the ring's own reach and a degree more, as the plane takes it), so the
    ground ways from its corridor's corners to the two points add up to at most the stretched
    reach: they lie in the ground ellipse of that reach.  That ellipse is drawn round the
    geodesic middle of the two points, each corner at its distance and bearing from the middle
    in the ellipse's own frame (the flat construction), a little grown for the difference, and
    over cos(pi / sides) more, so that its polygon's chords hold the ellipse.  The plan checks
    the corridor's corners all the same (:func:`_attempt`).  Under half the ground of the box
    round its disc (:func:`_box_in_request`), and as many fewer obstacles to fetch."""

    (lon0, lat0), (lon1, lat1) = (float(v) for v in ll[0]), (float(v) for v in ll[1])
    az, _, dist = _GEOD.inv(lon0, lat0, lon1, lat1)
    lon, lat, _ = _GEOD.fwd(lon0, lat0, az, dist / 2)
    half = dist / 2
    stretch = gnomonic_stretch(math.degrees(reach_m / 2 / EARTH_MEAN_RADIUS_M) + 1.0)
    major = max(reach_m * stretch * (1 + GROUND_SLACK) + GROUND_SLACK_M, dist * (1 + 1e-9)) / 2
    minor = math.sqrt(major * major - half * half)
    grow = 1 / math.cos(math.pi / ston_plan.ELLIPSE_SIDES)
    toward = float(_GEOD.inv(lon, lat, lon1, lat1)[0]) if half > 0 else 0.0
    t = np.linspace(0.0, 2 * math.pi, ston_plan.ELLIPSE_SIDES, endpoint=False)
    x, y = grow * major * np.cos(t), grow * minor * np.sin(t)
    n = len(t)
    elon, elat, _ = _GEOD.fwd(
        np.full(n, lon), np.full(n, lat), toward + np.degrees(np.arctan2(y, x)), np.hypot(x, y)
    )
    return from_lonlat(crs, np.column_stack([elon, elat])).tolist()


def _box_in_request(crs: CRS, ll: Any, reach_m: float) -> list[list[float]]:
    """The corners of the box, in the request's CRS, of the disc round the two points' middle
    (``ll``: both in lon/lat) that holds their corridor of reach ``reach_m`` (half its reach,
    and 5% and 10 m more for the difference between the plane and these degrees), for fetching
    the obstacles in it where the ellipse's hull does not hold the corridor."""
    radius_m = 1.05 * reach_m / 2 + 10.0
    lat = float(np.clip(np.abs(ll[:, 1]).max() + radius_m / 111_000.0, 0, 89.0))
    dlat = radius_m / 111_000.0
    dlon = radius_m / (111_000.0 * max(math.cos(math.radians(lat)), 1e-3))
    mid, grow = ll.mean(axis=0), np.array([dlon, dlat])
    lo = np.maximum(mid - grow, [-180.0, -89.9])
    hi = np.minimum(mid + grow, [180.0, 89.9])
    xy = from_lonlat(crs, np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]]))
    (x0, y0), (x1, y1) = xy.min(axis=0).tolist(), xy.max(axis=0).tolist()
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
