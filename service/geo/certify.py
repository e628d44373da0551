"""The certificate every path answer passes: its geodesics, sampled, against the obstacles' own.

An answer is a chain of geodesics between its bends, and an obstacle's edge
is the geodesic between its two vertices (the convention of the service:
see "Lines on the ellipsoid" in docs/guides/requests.md).  The solve's plane makes them
straight only nearly.  In the ellipsoidal gnomonic plane geodesics through
the centre are straight, and the others bow, more the longer they are and
the farther they pass from it: Tokyo to Seattle's one 7 500 km geodesic
bows 13 m from its chord in its plane.  In the azimuthal equidistant plane
(a route beyond one gnomonic plane's reach) they bow by kilometres.  So the
check is not made on the plane's straight lines: every returned segment, and
every edge of the obstacles near it, gets points along its geodesic,
projected into the plane,
until the chords between them stay within ``tolerance`` of the geodesic's
image (:func:`service.geo.drawing.along_geodesics`, its stray measured in the
plane).  The sampled answer is then tested against the sampled obstacles,
and a part of it deeper inside one than four times that tolerance fails the
check (samples of two geodesics that meet stray apart by at most twice it).

Far from every obstacle no fine samples are needed: the answer is sampled
to a metre first, then finer only where a chord comes within its tolerance
of an obstacle (``LEVELS``), and an obstacle edge only where it comes near
the answer.  A city-scale answer gains no samples: its geodesics bend in
the plane by far less than the tolerance.  A request CRS used as it is (a local engineering CRS) is checked as it is:
its straight lines are the answer's.
"""

from __future__ import annotations

import itertools

import numpy as np
import shapely
from numpy.typing import NDArray

from . import drawing, obstacles
from .projection import Working

GNOMONIC_TOLERANCE_M = 2.5e-7  # a chord's stray in the gnomonic plane: the check's depth is TOUCH_M
AEQD_TOLERANCE_M = 2.5e-4  # and in the azimuthal equidistant one, whose geodesics bend kilometres
MAX_SAMPLES = 400_000  # over the answer and the obstacles near it
LEVELS = (1.0, 1e-2, 1e-4)  # metres: the answer is sampled to these first, then finer only near obstacles


def tolerance(w: Working) -> float:
    return AEQD_TOLERANCE_M if "+proj=aeqd" in w.label else GNOMONIC_TOLERANCE_M


def _plane_stray(w: Working) -> drawing.Stray:
    """Plane metres from each geodesic's midpoint to its chord, both in the plane.  (Across it:
    the plane does not keep distances, so the midpoint's image need not be the chord's middle.)"""

    def stray(a_ll: NDArray[np.float64], b_ll: NDArray[np.float64]) -> NDArray[np.float64]:
        mid = drawing.geodesic_mid(a_ll, b_ll)
        ends = np.concatenate([a_ll, b_ll, mid])
        pa, pb, pm = np.split(w.forward(ends, ll=ends), 3)  # one transform, not three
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
    w: Working,
    pxy: NDArray[np.float64],
    tol: float,
    budget: int,
    skip: NDArray[np.intp] | None = None,
    ll: NDArray[np.float64] | None = None,
) -> tuple[tuple[NDArray[np.float64], NDArray[np.intp] | None], bool]:
    """:func:`sampled`, with where each of ``pxy``'s rows now stands (None: where it stood);
    the segments numbered in ``skip`` are not sampled; ``ll``: ``pxy`` in lon/lat, when known."""
    if w.plane is None or len(pxy) < 2:
        return (pxy, None), True
    if ll is None:
        ll = w.lonlat(pxy)
    dense_ll, bends, left = drawing.along_geodesics(w, ll, tol, _plane_stray(w), max_points=budget, skip=skip)
    if len(dense_ll) == len(ll):
        return (pxy, None), left == 0.0
    out = w.forward(dense_ll, ll=dense_ll)
    out[bends] = pxy  # the bends exactly as solved, not through a round trip
    return (out, bends), left == 0.0


def _sampled_near(
    w: Working, geoms: NDArray[np.object_], tol: float, budget: int, line: shapely.Geometry, margin: float
) -> tuple[NDArray[np.object_], bool]:
    """Obstacle lines and polygons with samples along their geodesic edges, where it matters:
    on the edges that stray from their geodesic by more than ``tol`` and come within that
    stray and ``margin`` of ``line``.  Every ring and line is chained into one to be
    measured and sampled at once (the joins between them are not sampled), then cut apart
    again at its own rows; a geometry with no such edge is returned as it is."""
    if w.plane is None:
        return geoms, True
    parts, part_of = shapely.get_parts(geoms, return_index=True)
    polys = shapely.get_type_id(parts) == 3
    rings, ring_of = shapely.get_rings(parts[polys], return_index=True)
    chains = np.concatenate([rings, parts[~polys]])
    flat, chain_of = shapely.get_coordinates(chains, return_index=True)
    if len(flat) < 2:
        return geoms, True
    ll = w.lonlat(flat)
    edge = chain_of[1:] == chain_of[:-1]
    strays = np.zeros(len(flat) - 1)
    strays[edge] = _plane_stray(w)(ll[:-1][edge], ll[1:][edge])
    todo = strays > tol
    if todo.any():
        shapely.prepare(line)
        segs = shapely.linestrings(np.stack([flat[:-1][todo], flat[1:][todo]], axis=1))
        todo[np.nonzero(todo)[0]] = shapely.dwithin(segs, line, strays[todo] + margin)
    if not todo.any():
        return geoms, True
    (dense, rows), ok = sampled_rows(w, flat, tol, budget, skip=np.nonzero(~todo)[0], ll=ll)
    if rows is None:
        rows = np.arange(len(flat))
    starts = np.searchsorted(chain_of, np.arange(len(chains) + 1))
    pieces = [dense[rows[a] : rows[b - 1] + 1] for a, b in itertools.pairwise(starts)]
    new = parts.copy()
    shells = np.nonzero(polys)[0]
    for j, k in enumerate(shells.tolist()):
        mine = [pieces[r] for r in np.nonzero(ring_of == j)[0].tolist()]
        new[k] = shapely.Polygon(mine[0], mine[1:])
    new[~polys] = [shapely.linestrings(p) for p in pieces[len(rings) :]]
    result = np.empty(len(geoms), dtype=object)
    for i in range(len(geoms)):
        mine = new[part_of == i]
        if len(mine) == 1:
            result[i] = mine[0]
        elif polys[part_of == i].all():
            result[i] = shapely.multipolygons(mine)
        else:
            result[i] = shapely.multilinestrings(mine)
    return result, ok


def check(
    w: Working, path: NDArray[np.float64], keep_out: obstacles.Outlines
) -> tuple[obstacles.Violation | None, str | None]:
    """The first feature the answer's geodesics enter, as :func:`service.geo.obstacles.violation` names it;
    and a note when the samples had to stop short of the tolerance (the check is then coarser).

    Far from every obstacle the answer needs no fine samples: it is sampled
    to a metre first, and only the chords that come within their tolerance
    and the check's depth of an obstacle are sampled finer, level by level
    (``LEVELS``), down to the check's own tolerance."""
    tol = tolerance(w)
    depth = max(obstacles.TOUCH_M, 4 * tol)
    levels = [t for t in LEVELS if t > tol] if _bent(w, path, tol) else []
    first = levels[0] if levels else tol
    line, ok = sampled(w, path, first, MAX_SAMPLES // 2)
    coarse = "the geodesic check ran out of samples before its tolerance: it was coarser"
    if keep_out.tree is None or len(line) < 2:
        return None, None if ok else coarse
    cand = keep_out.tree.query(shapely.linestrings(line), predicate="dwithin", distance=first + 4 * depth)
    if not len(cand):
        return None, None if ok else coarse
    geoms, ok_g = _sampled_near(
        w,
        keep_out.geoms[cand],
        tol,
        max(MAX_SAMPLES - len(line), 2),
        shapely.linestrings(line),
        first + 4 * depth,
    )
    ok = ok and ok_g
    near = obstacles.Outlines(geoms, keep_out.fids[cand])
    assert near.tree is not None
    prev = first
    for t in [*levels[1:], tol] if levels else []:
        # Chords farther than their tolerance and the depth from every obstacle are final.
        segs = shapely.linestrings(np.stack([line[:-1], line[1:]], axis=1))
        close = np.unique(near.tree.query(segs, predicate="dwithin", distance=prev + depth)[0])
        if not len(close):
            break
        far = np.setdiff1d(np.arange(len(segs)), close)
        (line, _), ok_t = sampled_rows(w, line, t, max(MAX_SAMPLES - len(line), 2), skip=far)
        ok, prev = ok and ok_t, t
    bad = obstacles.violation(line, near, ends=False, depth=depth)
    return bad, None if ok else coarse


RECHECKED = 8  # features a route is found in, in the plane, that are judged again one by one on its geodesics


def entered(
    w: Working, route: NDArray[np.float64], outlines: obstacles.Outlines
) -> list[obstacles.Violation]:
    """The features a route sent in (in the plane) enters or crosses, as the certificate judges an answer.

    The plane's straight lines are judged first (:func:`service.geo.obstacles.violations`).  In a
    plane whose chords bow from their geodesics, a route that runs along an obstacle's edge, as
    an answer drawn in another plane does, can seem to enter it by the bow (a millimetre, 750 km
    from the centre).  So what the plane finds is judged again on the geodesics of the route and
    of the features found, and only what is inside there too is kept: every answer the
    certificate passes is taken back.  An end inside a feature is a point, and is kept as found."""
    found = obstacles.violations(route, outlines, ends=True)
    if not found or w.plane is None:
        return found
    ends = [v for v in found if v.how == "has an end point inside"]
    rest = [v for v in found if v.how != "has an end point inside"]
    if not rest:
        return found
    confirmed: dict[int, obstacles.Violation] = {}
    left = {v.fid for v in rest}
    for _ in range(min(len(rest), RECHECKED)):
        keep = np.isin(outlines.fids, list(left))
        bad, _ = check(w, route, obstacles.Outlines(outlines.geoms[keep], outlines.fids[keep]))
        if bad is None:
            break
        confirmed[bad.fid] = bad
        left.discard(bad.fid)
    else:
        confirmed.update((v.fid, v) for v in rest if v.fid in left)  # past RECHECKED: as the plane found them
    return [*ends, *(confirmed[v.fid] for v in rest if v.fid in confirmed)]


def _bent(w: Working, pxy: NDArray[np.float64], tol: float) -> bool:
    """Whether some segment of the plane chain ``pxy`` strays from its geodesic by more than ``tol``."""
    if w.plane is None or len(pxy) < 2:
        return False
    ll = w.lonlat(pxy)
    return bool(np.any(_plane_stray(w)(ll[:-1], ll[1:]) > tol))
