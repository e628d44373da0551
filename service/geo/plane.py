"""A request's geometry in the working plane: checked, projected, and quoted back.

:mod:`service.geo.projection` chooses the plane; this module puts the request's
coordinate arrays into it, each still traceable to its place in the body.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS

from ..problems import Place
from . import cap, geojson
from .projection import Around, Working, angles, around, check_finite, choose, crs_name, to_lonlat, to_wgs84


@dataclass(frozen=True)
class Plane:
    """The route and the obstacle layer in the working plane ``w``.

    ``xy[k]`` holds the rows of the layer's source ``k`` in the plane: the
    layer's table and its plane coordinates side by side."""

    w: Working
    route: NDArray[np.float64]
    xy: list[NDArray[np.float64]]
    layer: geojson.Features  # the request's obstacles, cut to the route's cap (see :mod:`service.geo.cap`)
    cap: Cap | None = None  # the cap they were cut to, when some reached out of it

    def beyond_cap(self, ll: NDArray[np.float64]) -> bool:
        """Whether some of the lon/lat points ``ll`` come within half the cap's margin of its
        edge, where obstacles were cut or dropped: a way round that went there is not known
        to be clear."""
        c = self.cap
        return c is not None and bool(np.any(angles(ll, c.lat0, c.lon0) > c.radius - cap.MARGIN_DEG / 2))


@dataclass(frozen=True)
class Cap:
    """The cap of the globe, centred on (lat0, lon0), of ``radius`` degrees, obstacles were cut to."""

    lat0: float
    lon0: float
    radius: float


def place_of(w: Working, pw: NDArray[np.float64]) -> Place:
    """A working-plane point as a message names it: in the request's CRS."""
    x, y = w.inverse(pw.reshape(1, 2))[0]
    return Place((float(x), float(y)), crs_name(w.crs), w.geographic)


def lonlat(crs: CRS, route: geojson.Source) -> NDArray[np.float64]:
    """The route in WGS 84 lon/lat, checked, to find what the obstacles hold near it."""
    if crs.is_geographic:
        geojson.check_lonlat(route.arr, route.pointer)
    return to_lonlat(crs, route.arr, route.pointer)


@dataclass
class Stacked:
    """Source arrays stacked into one, checked, and in WGS 84 lon/lat."""

    xy: NDArray[np.float64]  # the stacked rows as sent (a stored layer's in lon/lat)
    starts: NDArray[np.intp]  # each source's first row, then the total
    where: Callable[[int], str]  # a row's JSON pointer
    stored: NDArray[np.bool_]  # rows that hold lon/lat already
    ll: NDArray[np.float64]  # every row in lon/lat


def stack(crs: CRS, srcs: list[geojson.Source]) -> Stacked:
    """The sources stacked; rows in the request's CRS range-checked (when it is lon/lat) and taken
    to lon/lat once, and kept with their source; rows whose lon/lat is known already (a stored
    layer's, or taken there at the parse) as they are."""
    lens = np.fromiter((len(s.arr) for s in srcs), dtype=np.intp, count=len(srcs))
    xy = np.vstack([s.arr for s in srcs])
    starts = np.r_[0, np.cumsum(lens)].astype(np.intp)
    where = geojson.locator(srcs, starts)
    stored = np.repeat(np.fromiter((s.lonlat for s in srcs), dtype=bool, count=len(srcs)), lens)
    ll = xy.copy()
    done = stored.copy()
    for i, s in enumerate(srcs):
        if not s.lonlat and s.ll is not None:
            ll[starts[i] : starts[i + 1]] = s.ll
            done[starts[i] : starts[i + 1]] = True
    mine = np.nonzero(~done)[0]

    def mine_where(i: int) -> str:
        return where(int(mine[i]))

    if len(mine):
        if crs.is_geographic:
            geojson.check_lonlat(xy[mine], mine_where)
        ll[mine] = to_lonlat(crs, xy[mine], mine_where)
    for i, s in enumerate(srcs):
        if not s.lonlat and s.ll is None:
            s.ll = ll[starts[i] : starts[i + 1]]
    return Stacked(xy, starts, where, stored, ll)


def project(
    crs: CRS, srcs: list[geojson.Source], centre_on_first: bool = False
) -> tuple[Working, NDArray[np.float64], NDArray[np.intp]]:
    """Check and project every source array; returns the stacked result and each array's start row.

    The plane is centred on the first source (a path's route) with
    ``centre_on_first``, else on all of them.  Each coordinate goes to lon/lat
    once; sources that hold lon/lat already (a stored layer's) go straight on."""
    return _project(crs, stack(crs, srcs), len(srcs[0].arr) if centre_on_first else 0)


def _project(
    crs: CRS, st: Stacked, centre_rows: int, where_on: Around | None = None
) -> tuple[Working, NDArray[np.float64], NDArray[np.intp]]:
    allxy, starts, where, stored, ll = st.xy, st.starts, st.where, st.stored, st.ll
    w = choose(crs, allxy, where, centre_rows, ll=ll, where_on=where_on)
    if w.plane is None and stored.any():
        # The request's CRS used as it is: stored lon/lat into it first.
        t = to_wgs84(crs)
        assert t is not None
        x, y = t.transform(ll[stored, 0], ll[stored, 1], direction="INVERSE")
        allxy[stored] = np.column_stack([x, y])
    proj = w.forward(allxy, ll=ll)
    check_finite(proj, where, "coordinate")
    return w, proj, starts


def place(
    crs: CRS,
    route: geojson.Source,
    layer: geojson.Features,
    grow_m: float = 0.0,
    reach_ll: NDArray[np.float64] | None = None,
) -> Plane:
    """The route and every array of the layer in one working plane, centred on the route.

    Obstacles reaching out of the cap the path can reach (the route's, grown
    by a degree and ``grow_m``) are cut to it first (:mod:`service.geo.cap`).
    Sources whose lon/lat is known (taken there at the parse) are not taken
    there again; nor is anything after the cut.  ``reach_ll``: lon/lat points
    the path may reach beyond the route (a detour's), which the cap holds too."""
    srcs = [route, *layer.sources]
    st = stack(crs, srcs)
    n = len(route.arr)
    on = around(st.ll, n)
    own = on.own if reach_ll is None else max(on.own, float(angles(reach_ll, on.lat0, on.lon0).max()))
    rad = cap.radius(own, grow_m)
    far = on.angles[n:] > rad
    held = Cap(on.lat0, on.lon0, rad) if far.any() else None
    cut = 0
    if far.any():
        rows = st.starts[1:] - n  # each of the layer's sources' first row in ``far``, then the total
        out_of = {k for k in range(len(layer.sources)) if far[rows[k] : rows[k + 1]].any()}
        ll = [st.ll[n + rows[k] : n + rows[k + 1]] for k in range(len(layer.sources))]
        cut = len(
            {f for f, k in layer.lines if k in out_of}
            | {f for f, rs in layer.polygons if any(k in out_of for k in rs)}
            | {int(f) for fs, k in layer.points if k in out_of for f in fs}
        )
        layer = cap.cut(layer, ll, out_of, on.lat0, on.lon0, rad)
        srcs = [route, *layer.sources]
        st = stack(crs, srcs)
        on = around(st.ll, n)
    w, proj, starts = _project(crs, st, n, on)
    if cut:
        w = replace(
            w,
            reason=f"{w.reason}; {cut} obstacle feature{'s' if cut > 1 else ''} reaching beyond the route's "
            f"cap ({own:.1f} degrees and a margin) {'were' if cut > 1 else 'was'} cut to it",
        )
    xy = [proj[starts[i] : starts[i + 1]] for i in range(1, len(srcs))]
    return Plane(w, proj[: starts[1]], xy, layer, held)
