"""A request's geometry in the working plane: checked, projected, and quoted back.

:mod:`service.projection` chooses the plane; this module puts the request's
coordinate arrays into it, each still traceable to its place in the body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import geo
from .projection import Working, check_finite, choose, parse_crs, to_wgs84


@dataclass(frozen=True)
class Plane:
    """The route and the obstacle layer in the working plane ``w``.

    ``arrays`` maps ``id()`` of every source array, the route's and each of
    the layer's, to its rows in the plane, which is how the obstacle modules
    look them up."""

    w: Working
    route: NDArray[np.float64]
    arrays: dict[int, NDArray[np.float64]]


def quote(w: Working, pw: NDArray[np.float64]) -> str:
    """A working-plane point as a message quotes it: in the request's CRS."""
    x, y = w.inverse(pw.reshape(1, 2))[0]
    digits = f"[{x:.7g}, {y:.7g}]" if w.geographic else f"[{x:.3f}, {y:.3f}]"
    return f"{digits} ({w.crs.to_string()})"


def lonlat(crs_text: str, route: geo.Source) -> NDArray[np.float64]:
    """The route in WGS 84 lon/lat, checked, to find what a stored layer holds near it."""
    crs = parse_crs(crs_text)
    if crs.is_geographic:
        geo.check_lonlat(route.arr, route.pointer)
    to_ll = to_wgs84(crs)
    if to_ll is None:
        return route.arr
    x, y = to_ll.transform(route.arr[:, 0], route.arr[:, 1])
    ll = np.column_stack([x, y])
    check_finite(ll, route.pointer, "coordinate")
    return ll


def project(crs_text: str, srcs: list[geo.Source]) -> tuple[Working, NDArray[np.float64], NDArray[np.intp]]:
    """Check and project every source array; returns the stacked result and each array's start row."""
    crs = parse_crs(crs_text)
    allxy = np.vstack([s.arr for s in srcs])
    starts = np.cumsum([0] + [len(s.arr) for s in srcs])
    where = geo.locator(srcs, starts)
    if crs.is_geographic:
        geo.check_lonlat(allxy, where)
    w = choose(crs, allxy, where)
    proj = w.forward(allxy)
    check_finite(proj, where, "coordinate")
    return w, proj, starts


def place(crs_text: str, route: geo.Source, layer: geo.Layer) -> Plane:
    """The route and every array of the layer in one working plane, chosen for all of them."""
    srcs = [route, *layer.sources]
    w, proj, starts = project(crs_text, srcs)
    arrays = {id(s.arr): proj[starts[i] : starts[i + 1]] for i, s in enumerate(srcs)}
    return Plane(w, arrays[id(route.arr)], arrays)
