"""GeoJSON out: answers in the request's CRS, cut at the antimeridian (RFC 7946 3.1.9),
with the diagnostics that say how they were found."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
import shapely.affinity
from numpy.typing import NDArray
from shapely import Polygon

import ston_core

from ..geo import drawing
from ..geo.plane import Plane
from ..geo.projection import Working, crs_name
from ..problems import problem
from ..settings import Settings
from .parse import HullRecord, PathRecord

if TYPE_CHECKING:
    from .solve import SolvedHull, SolvedPath


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, ..., 21st."""
    tens, ones = n % 100, n % 10
    suffix = "th" if 11 <= tens <= 13 else {1: "st", 2: "nd", 3: "rd"}.get(ones, "th")
    return f"{n}{suffix}"


def back(
    w: Working, path_w: NDArray[np.float64], route_w: NDArray[np.float64], route_xy: NDArray[np.float64]
) -> NDArray[np.float64]:
    """A path from the working plane in the request CRS.

    Vertices the solve left where they were (the ends always, and every
    vertex of a run stopped before its first sweep) come back bit for bit as
    the request sent them, not through a round trip of the projection.
    """
    out = w.inverse(path_w)
    sent = {row.tobytes(): i for i, row in enumerate(np.ascontiguousarray(route_w))}
    for j, row in enumerate(np.ascontiguousarray(path_w)):
        i = sent.get(row.tobytes())
        if i is not None:
            out[j] = route_xy[i]
    out[0], out[-1] = route_xy[0], route_xy[-1]
    if not np.all(np.isfinite(out)):
        raise problem("Projection failed", "the result cannot be projected back to the request CRS")
    return out


def line_geometry(w: Working, xy: NDArray[np.float64]) -> tuple[dict[str, Any], NDArray[np.intp]]:
    """A LineString, or a MultiLineString cut at the antimeridian (RFC 7946 3.1.9) where the
    geodesic between two positions crosses it; and where each of ``xy``'s positions stands in
    the geometry's positions, counted through its parts in order."""
    at = np.arange(len(xy))
    if not w.geographic:
        return {"type": "LineString", "coordinates": xy.tolist()}, at
    jumps = np.nonzero(np.abs(np.diff(xy[:, 0])) > 180)[0]
    if len(jumps) == 0:
        return {"type": "LineString", "coordinates": xy.tolist()}, at
    parts, cur = [], [xy[0].tolist()]
    cuts = set(jumps.tolist())
    for i in range(len(xy) - 1):
        p, q = xy[i], xy[i + 1]
        if i in cuts:
            side = 180.0 if p[0] > 0 else -180.0
            lat = drawing.antimeridian_lat(p, q)
            cur.append([side, lat])
            parts.append(cur)
            cur = [[-side, lat]]
        cur.append(q.tolist())
    parts.append(cur)
    # Each cut adds two positions, the part's end and the next part's start.
    return {"type": "MultiLineString", "coordinates": parts}, at + 2 * np.searchsorted(jumps, at, side="left")


def _ccw_rings(geom: Any) -> list[list[list[float]]]:
    """The polygons of ``geom`` as GeoJSON Polygon coordinates, exteriors counter-clockwise."""
    polys = [g for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon" and not g.is_empty]
    return [[shapely.get_coordinates(shapely.orient_polygons(p).exterior).tolist()] for p in polys]


def polygon_geometry(w: Working, ring: NDArray[np.float64]) -> dict[str, Any]:
    """A Polygon from an open ring, or a MultiPolygon cut at the antimeridian (RFC 7946 3.1.9).

    The ring's order comes from the working plane; in lon/lat it is unwrapped
    to continuous longitudes, cut at every multiple of 180, and the pieces
    shifted back.  A ring that winds once around a pole is closed through it.
    """
    steps = np.zeros(len(ring))
    winding = 0.0
    if w.geographic:
        d = np.diff(np.r_[ring[:, 0], ring[:1, 0]])
        wrap = np.where(d > 180, -360.0, np.where(d < -180, 360.0, 0.0))
        steps[1:] = np.cumsum(wrap[:-1])
        winding = float(wrap.sum())
    if not np.any(steps) and winding == 0:
        geom = Polygon(ring)
        return {"type": "Polygon", "coordinates": _ccw_rings(geom)[0]}
    un = np.c_[ring[:, 0] + steps, ring[:, 1]]
    if winding:
        # Around a pole: the unwrapped ring ends a whole turn from its start;
        # close it along the pole.  Counter-clockwise seen from outside the
        # sphere runs east around the north pole and west around the south.
        pole = 90.0 if winding > 0 else -90.0
        lon_close = un[0, 0] + winding
        un = np.vstack([un, [lon_close, ring[0, 1]], [lon_close, pole], [un[0, 0], pole]])
    geom = shapely.make_valid(Polygon(un))
    lo = math.floor((float(un[:, 0].min()) + 180.0) / 360.0)
    hi = math.floor((float(un[:, 0].max()) + 180.0) / 360.0)
    pieces = []
    for k in range(lo, hi + 1):
        box = shapely.box(-180.0 + 360.0 * k, -90.0, 180.0 + 360.0 * k, 90.0)
        part = shapely.intersection(geom, box)
        if not part.is_empty:
            pieces.append(shapely.affinity.translate(part, xoff=-360.0 * k))
    # Pieces of one side that meet along a cut (a polar cap's seam) merge again.
    rings = _ccw_rings(shapely.union_all(pieces))
    if len(rings) == 1:
        return {"type": "Polygon", "coordinates": rings[0]}
    return {"type": "MultiPolygon", "coordinates": rings}


@dataclass(frozen=True)
class Run:
    """How a solve went, as every answer says it: of one run of the core, or of a route's
    pieces together."""

    sweeps: int
    converged: bool
    stop_reason: str
    processors: dict[str, int]  # initial, final, inserted, deleted
    length_history_m: list[float]
    working_crs: str
    working_crs_reason: str

    @classmethod
    def of(cls, res: ston_core.TightenResult | ston_core.HullResult, w: Working) -> Run:
        p = res.processors
        return cls(
            res.sweeps,
            res.converged,
            res.stop_reason,
            {"initial": p.initial, "final": p.final, "inserted": p.inserted, "deleted": p.deleted},
            res.length_history.tolist(),
            w.label,
            w.reason,
        )

    def diagnostics(self, crs: Any, warnings: list[str]) -> dict[str, Any]:
        return {
            "sweeps": self.sweeps,
            "converged": self.converged,
            "stop_reason": self.stop_reason,
            "processors": self.processors,
            "length_history_m": self.length_history_m,
            "crs": crs_name(crs),
            "working_crs": self.working_crs,
            "working_crs_reason": self.working_crs_reason,
            "warnings": warnings,
        }


def verified(res: ston_core.TightenResult) -> dict[str, Any]:
    """What ``verify`` asked of a run: its gap to the exact shortest homotopic path, and whether
    its homotopy class was checked."""
    gap = res.optimality_gap
    return {
        "optimality_gap": gap if gap is not None and math.isfinite(gap) else None,
        "homotopy_verified": res.homotopy_verified,
    }


def path_answer(
    req: PathRecord,
    crs: Any,
    run: Run,
    geometry: dict[str, Any],
    bends: list[int],
    lengths_m: tuple[float, float],
    warnings: list[str],
    obstacle_points: int,
    checked: dict[str, Any] | None,
    **more: Any,
) -> dict[str, Any]:
    """The one answer of a path, tightened or smoothed, in one plane or in pieces (and each of a
    plan's paths): its geometry, ``lengths_m`` (the path's and the route's) on the ground, its
    ``bends``, and the diagnostics: the ``run``, ``more`` of the way it was solved, the stored
    layers read, and what ``verify`` found (``checked``, None when it was not asked)."""
    diagnostics = run.diagnostics(crs, warnings)
    diagnostics["obstacle_points"] = obstacle_points
    diagnostics["sample_spacing_m"] = None  # deprecated: nothing is sampled
    diagnostics.update(more)
    if req.fetched:
        diagnostics["layers"] = req.fetched
    if req.opts.verify and checked is not None:
        diagnostics.update(checked)
    return {
        "type": "Feature",
        "geometry": geometry,
        "properties": {
            "length_m": lengths_m[0],
            "input_length_m": lengths_m[1],
            "bends": bends,
            "diagnostics": diagnostics,
        },
    }


def path_feature(req: PathRecord, pl: Plane, solved: SolvedPath, settings: Settings) -> dict[str, Any]:
    """The answer of tighten and smooth: the path as a Feature, lengths on the ground."""
    res, w, warnings = solved.result, pl.w, solved.warnings
    more: dict[str, Any] = {}
    if solved.detours:
        more["detours"] = solved.detours
    if req.opts.snapshots:
        snaps = sorted(res.snapshots.items())
        total = sum(len(p) for _, p in snaps)
        if total > settings.max_snapshot_vertices:
            # Processors inserted during the run made them larger than asked:
            # keep evenly spaced ones and the last.
            step = math.ceil(total / settings.max_snapshot_vertices)
            snaps = snaps[::-1][::step][::-1]
            warnings.append(
                f"snapshots thinned to every {ordinal(step)} of those asked, to stay under the size limit"
            )
        more["snapshots"] = [
            {"sweep": s, "coordinates": back(w, p, pl.route, req.route.arr).tolist()} for s, p in snaps
        ]
    xy = back(w, res.path, pl.route, req.route.arr)
    geometry, bends = drawn(w, xy, req.opts, warnings)
    return path_answer(
        req,
        w.crs,
        Run.of(res, w),
        geometry,
        bends,
        (res.length, w.ground_length(pl.route)),
        warnings,
        solved.obstacle_points,
        verified(res),
        **more,
    )


def drawn(
    w: Working, xy: NDArray[np.float64], opts: Any, warnings: list[str]
) -> tuple[dict[str, Any], list[int]]:
    """A path's geometry as ``opts.draw`` asks (its geodesics drawn within ``draw_tolerance_m``
    in the request's CRS, or its bends alone), and where each of ``xy``'s positions stands in it."""
    bends = np.arange(len(xy))
    if opts.draw == "geodesic" and len(xy) > 1:
        dense, bends, left = drawing.along_geodesics(w, w.request_lonlat(xy), opts.draw_tolerance_m)
        if left:
            warnings.append(
                f"the drawing stopped at {len(dense)} positions: straight lines between some of them stray up "
                f"to {left:.3g} m from the geodesic, more than draw_tolerance_m; the bends are exact"
            )
        if len(dense) > len(xy):
            added = np.ones(len(dense), dtype=bool)
            added[bends] = False
            out = np.empty_like(dense)
            out[bends] = xy  # the bends as they are answered, bit for bit
            out[added] = w.request_from_lonlat(dense[added])
            xy = out
    geometry, at = line_geometry(w, xy)
    return geometry, at[bends].tolist()


def hull_feature(req: HullRecord, w: Working, solved: SolvedHull) -> dict[str, Any]:
    """The answer of hull: the polygon as a Feature, its area and perimeter on the ground."""
    h = solved.result
    diagnostics = Run.of(h, w).diagnostics(w.crs, solved.warnings)
    diagnostics["vertices"] = len(solved.ring)
    diagnostics["input_points"] = req.layer.vertex_count()
    if req.opts.snapshots:
        diagnostics["snapshots"] = [
            {"sweep": sweep, "coordinates": w.inverse(band).tolist()}
            for sweep, band in sorted(h.snapshots.items())
        ]
    return {
        "type": "Feature",
        "geometry": polygon_geometry(w, solved.ring),
        "properties": {
            "area_m2": solved.area_m2,
            "perimeter_m": solved.perimeter_m,
            "diagnostics": diagnostics,
        },
    }
