"""The certificate every path answer passes: its geodesics, sampled, against the obstacles' own.

An answer is a chain of geodesics between its bends, and an obstacle's edge
is the geodesic between its two vertices (the convention of the service:
see the README's "Lines on the ellipsoid").  The solve's plane makes them
straight only nearly: the ellipsoidal gnomonic plane to a fraction of a
micrometre over 3 500 km and 0.3 mm over 6 900 km (measured as the midpoint's
distance from the chord), the azimuthal equidistant one (a route beyond one
gnomonic plane's reach) only to within kilometres.  So the check is not made on
the plane's straight lines: every returned segment, and every edge of the
obstacles near it, gets points along its geodesic, projected into the plane,
until the chords between them stay within ``tolerance`` of the geodesic's
image (:func:`service.drawing.along_geodesics`, its stray measured in the
plane).  The sampled answer is then tested against the sampled obstacles,
and a part of it deeper inside one than four times that tolerance fails the
check (samples of two geodesics that meet stray apart by at most twice it).

A city-scale answer gains no samples: its geodesics bend in the plane by
far less than the tolerance, and the check is the plane's to the nanometre.
A request CRS used as it is (a local engineering CRS) is checked as it is:
its straight lines are the answer's.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray

from . import drawing, obstacles
from .projection import Working

GNOMONIC_TOLERANCE_M = 2.5e-7  # a chord's stray in the gnomonic plane: the check's depth is TOUCH_M
AEQD_TOLERANCE_M = 2.5e-4  # and in the azimuthal equidistant one, whose geodesics bend kilometres
MAX_SAMPLES = 400_000  # over the answer and the obstacles near it


def tolerance(w: Working) -> float:
    return AEQD_TOLERANCE_M if "+proj=aeqd" in w.label else GNOMONIC_TOLERANCE_M


def _plane_stray(w: Working) -> drawing.Stray:
    """Plane metres from each geodesic's midpoint to its chord, both in the plane.  (Across it:
    the plane does not keep distances, so the midpoint's image need not be the chord's middle.)"""

    def stray(a_ll: NDArray[np.float64], b_ll: NDArray[np.float64]) -> NDArray[np.float64]:
        mid = drawing.geodesic_mid(a_ll, b_ll)
        pa, pb, pm = (w.forward(x, ll=x) for x in (a_ll, b_ll, mid))
        d, r = pb - pa, pm - pa
        cross = np.abs(d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0])
        return np.asarray(cross / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300))

    return stray


def sampled(
    w: Working, pxy: NDArray[np.float64], tol: float, budget: int
) -> tuple[NDArray[np.float64], bool]:
    """The plane chain ``pxy`` with samples along each geodesic, its own rows kept as they are;
    and whether it met the tolerance within ``budget`` samples."""
    (out, _), ok = sampled_rows(w, pxy, tol, budget)
    return out, ok


def sampled_rows(
    w: Working, pxy: NDArray[np.float64], tol: float, budget: int, skip: NDArray[np.intp] | None = None
) -> tuple[tuple[NDArray[np.float64], NDArray[np.intp] | None], bool]:
    """:func:`sampled`, with where each of ``pxy``'s rows now stands (None: where it stood);
    the segments numbered in ``skip`` are not sampled."""
    if w.plane is None or len(pxy) < 2:
        return (pxy, None), True
    ll = w.lonlat(pxy)
    dense_ll, bends, left = drawing.along_geodesics(w, ll, tol, _plane_stray(w), max_points=budget, skip=skip)
    if len(dense_ll) == len(ll):
        return (pxy, None), left == 0.0
    out = w.forward(dense_ll, ll=dense_ll)
    out[bends] = pxy  # the bends exactly as solved, not through a round trip
    return (out, bends), left == 0.0


def _bends(w: Working, geoms: NDArray[np.object_], tol: float) -> bool:
    """Whether some edge of ``geoms`` strays from its geodesic by more than ``tol``: all measured
    at once, before any geometry is rebuilt (at city scale none does)."""
    if w.plane is None:
        return False
    parts = shapely.get_parts(geoms)
    polys = shapely.get_type_id(parts) == 3
    chains = np.concatenate([shapely.get_rings(parts[polys]), parts[~polys]])
    xy, k = shapely.get_coordinates(chains, return_index=True)
    same = k[1:] == k[:-1]
    if not same.any():
        return False
    a, b = w.lonlat(xy[:-1][same]), w.lonlat(xy[1:][same])
    return bool(np.any(_plane_stray(w)(a, b) > tol))


def _sampled_geoms(
    w: Working, geoms: NDArray[np.object_], tol: float, budget: int
) -> tuple[NDArray[np.object_], bool]:
    """Obstacle lines and polygons with samples along each geodesic edge, all sampled at once:
    their rings are chained into one, and cut apart again at their own rows."""
    parts, part_of = shapely.get_parts(geoms, return_index=True)
    kinds = shapely.get_type_id(parts)
    chains: list[NDArray[np.float64]] = []
    for g, k in zip(parts, kinds, strict=True):
        rings = [g] if k in (1, 2) else [g.exterior, *g.interiors]
        chains += [shapely.get_coordinates(r) for r in rings]
    flat = np.vstack(chains)
    ends = np.cumsum([len(c) for c in chains])
    starts = ends - [len(c) for c in chains]
    # The segments joining one chain to the next are no edges: they are not sampled.
    (dense, rows), ok = sampled_rows(w, flat, tol, budget, skip=starts[1:] - 1)
    if rows is None:
        rows = np.arange(len(flat))
    # Chain k's rows, and the samples between them; the joins between chains are dropped.
    pieces = [dense[rows[a] : rows[b - 1] + 1] for a, b in zip(starts, ends, strict=True)]
    out, at = [], 0
    for g, k in zip(parts, kinds, strict=True):
        if k in (1, 2):
            out.append(shapely.linestrings(pieces[at]))
            at += 1
        else:
            n = 1 + len(g.interiors)
            out.append(shapely.Polygon(pieces[at], pieces[at + 1 : at + n]))
            at += n
    result = np.empty(len(geoms), dtype=object)
    for i in range(len(geoms)):
        mine = [g for g, p in zip(out, part_of.tolist(), strict=True) if p == i]
        if len(mine) == 1:
            result[i] = mine[0]
        elif all(shapely.get_type_id(g) == 3 for g in mine):
            result[i] = shapely.multipolygons(mine)
        else:
            result[i] = shapely.multilinestrings(mine)
    return result, ok


def check(
    w: Working, path: NDArray[np.float64], keep_out: obstacles.Outlines
) -> tuple[obstacles.Violation | None, str | None]:
    """The first feature the answer's geodesics enter, as :func:`service.obstacles.violation` names it;
    and a note when the samples had to stop short of the tolerance (the check is then coarser)."""
    tol = tolerance(w)
    line, ok = sampled(w, path, tol, MAX_SAMPLES // 2)
    coarse = "the geodesic check ran out of samples before its tolerance: it was coarser"
    if keep_out.tree is None or len(line) < 2:
        return None, None if ok else coarse
    depth = max(obstacles.TOUCH_M, 4 * tol)
    cand = keep_out.tree.query(shapely.linestrings(line), predicate="dwithin", distance=4 * depth)
    if not len(cand):
        return None, None if ok else coarse
    geoms = keep_out.geoms[cand]
    if _bends(w, geoms, tol):
        geoms, ok_g = _sampled_geoms(w, geoms, tol, max(MAX_SAMPLES - len(line), 2))
        ok = ok and ok_g
    near = obstacles.Outlines(geoms, keep_out.fids[cand])
    bad = obstacles.violation(line, near, ends=False, depth=depth)
    return bad, None if ok else coarse
