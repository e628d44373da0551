"""Answers that draw right: points along each geodesic, so that straight lines between positions stay on it.

The solve's answer is a chain of geodesics between its bends.  GeoJSON has
no geodesics: RFC 7946 reads the line between two positions as straight in
lon/lat, and web maps (Leaflet, OpenLayers, MapLibre, Google Maps) draw it
straight in Web Mercator.  Across an ocean either straight line strays
kilometres from the geodesic, onto land the geodesic clears.  So each
geodesic gets points along it until, between consecutive positions, the
straight line in lon/lat and the one in Web Mercator (for a lon/lat request),
or in the request's projected CRS, stay within ``tolerance_m`` of it on the
ground.  A city-scale answer gains no points: its geodesics are too short to
bend by that much.

How far a chord strays is measured where it strays most for a short arc,
at the middle: the ground distance between the geodesic's midpoint and the
chord's.  A geodesic whose chord strays more is cut into pieces, as many as
the square root of the ratio says (the stray of a chord falls with the
square of its length), and each piece measured again.

The antimeridian is cut where the geodesic itself crosses it, found by
bisection along the geodesic, not by interpolating in lon/lat.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from .projection import GEOD, Working

MERCATOR_LAT = 85.0511287798066  # where Web Mercator's square world ends
MAX_ROUNDS = 8  # of cutting: each round meets the tolerance for all but the rare strongly bent arcs
MAX_POINTS = 100_000  # in one drawing: past it, the drawing stops where it is and says how far it strays
MAX_CUT = 4096  # pieces one geodesic is cut into in one round


def _mercator_y(lat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Web Mercator's northing, in units of its sphere's radius (EPSG:3857 is spherical)."""
    phi = np.radians(np.clip(lat, -MERCATOR_LAT, MERCATOR_LAT))
    return np.asarray(np.log(np.tan(np.pi / 4 + phi / 2)))


def _mercator_lat(y: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(np.degrees(2 * np.arctan(np.exp(y)) - np.pi / 2))


def _unwrap(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``b``'s longitudes moved by whole turns to lie within 180° of ``a``'s."""
    out = b.copy()
    out[:, 0] = a[:, 0] + (b[:, 0] - a[:, 0] + 180.0) % 360.0 - 180.0
    return out


def geodesic_mid(a_ll: NDArray[np.float64], b_ll: NDArray[np.float64]) -> NDArray[np.float64]:
    az, _, dist = GEOD.inv(a_ll[:, 0], a_ll[:, 1], b_ll[:, 0], b_ll[:, 1])
    lon, lat, _ = GEOD.fwd(a_ll[:, 0], a_ll[:, 1], az, np.asarray(dist) / 2.0)
    return np.column_stack([lon, lat])


def _stray(w: Working, a_ll: NDArray[np.float64], b_ll: NDArray[np.float64]) -> NDArray[np.float64]:
    """Metres between each geodesic's midpoint and its chord's midpoint, the worst of the
    drawings that matter for the request's CRS."""
    mid = geodesic_mid(a_ll, b_ll)
    if w.geographic:
        b_un = _unwrap(a_ll, b_ll)
        chords = [(a_ll + b_un) / 2.0]  # straight in lon/lat, as RFC 7946 reads it
        # Straight in Web Mercator, as web maps draw it: its easting is the longitude's.  Past
        # its edge at ±85.05° a web map draws nothing, so there the lon/lat chord alone counts.
        y = (_mercator_y(a_ll[:, 1]) + _mercator_y(b_un[:, 1])) / 2
        merc = np.column_stack([chords[0][:, 0], _mercator_lat(y)])
        beyond = np.maximum(np.abs(a_ll[:, 1]), np.abs(b_ll[:, 1])) > MERCATOR_LAT
        merc[beyond] = mid[beyond]
        chords.append(merc)
    else:  # straight in the request's projected CRS
        pa, pb = np.split(w.request_from_lonlat(np.concatenate([a_ll, b_ll])), 2)
        chords = [w.request_lonlat((pa + pb) / 2.0)]
    # Every chord's midpoint against the geodesic's, in one call.
    c = np.concatenate(chords)
    m = np.tile(mid, (len(chords), 1))
    _, _, d = GEOD.inv(m[:, 0], m[:, 1], c[:, 0], c[:, 1])
    d = np.nan_to_num(np.asarray(d, dtype=float), nan=np.inf).reshape(len(chords), len(a_ll))
    return np.asarray(d.max(axis=0))


Stray = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


def along_geodesics(
    w: Working,
    ll: NDArray[np.float64],
    tolerance_m: float,
    stray: Stray | None = None,
    max_points: int | None = None,
    skip: NDArray[np.intp] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.intp], float]:
    """The lon/lat chain ``ll`` with points added along each geodesic; where each of ``ll``'s
    positions (the bends) now stands; and how far, in metres, a chord still strays where the
    drawing had to stop short of the tolerance (0 when it did not).

    ``stray(a, b)`` says how far each chord from a to b strays from its
    geodesic (by default as drawn on a web map, :func:`_stray`); at most
    ``max_points`` positions (by default MAX_POINTS).  The geodesics numbered in ``skip``
    (the one from ``ll[i]`` to ``ll[i + 1]`` is number i) are left as they are."""
    measure: Stray = stray or (lambda a, b: _stray(w, a, b))
    cap = MAX_POINTS if max_points is None else max_points
    chains = [ll[i : i + 2] for i in range(len(ll) - 1)]  # one per geodesic, its points in order
    todo = np.arange(len(chains))
    if skip is not None:
        todo = np.setdiff1d(todo, skip)
    total = len(ll)
    left = 0.0
    for round_ in range(MAX_ROUNDS + 1):
        if not len(todo):
            break
        a = np.vstack([chains[k][:-1] for k in todo])
        b = np.vstack([chains[k][1:] for k in todo])
        owner = np.repeat(todo, [len(chains[k]) - 1 for k in todo])
        strays = measure(a, b)
        over = np.nonzero(strays > tolerance_m)[0]
        if not len(over):
            break
        # A chord's stray falls with the square of its length: cut each into enough pieces.
        pieces = np.where(
            np.isfinite(strays[over]), np.ceil(np.sqrt(strays[over] / tolerance_m) * 1.1) + 1, 64
        ).clip(2, MAX_CUT)
        if round_ == MAX_ROUNDS or total + int((pieces - 1).sum()) > cap:
            left = float(np.max(strays[over]))
            break
        total += int((pieces - 1).sum())
        first = np.searchsorted(owner, owner[over])  # each bad piece's place in its chain
        cut: dict[int, list[tuple[int, int]]] = {}
        for i, f, n in zip(over.tolist(), first.tolist(), pieces.astype(int).tolist(), strict=True):
            cut.setdefault(int(owner[i]), []).append((i - f, n))
        for k, bad in cut.items():
            c = chains[k]
            parts: list[NDArray[np.float64]] = []
            start = 0
            for j, n in bad:
                inner = np.asarray(
                    GEOD.npts(c[j, 0], c[j, 1], c[j + 1, 0], c[j + 1, 1], n - 1), dtype=np.float64
                )
                parts += [c[start : j + 1], inner.reshape(-1, 2)]
                start = j + 1
            parts.append(c[start:])
            chains[k] = np.vstack(parts)
        todo = np.asarray(sorted(cut), dtype=np.intp)
    sizes = np.array([len(c) - 1 for c in chains], dtype=np.intp)
    bends = np.r_[0, np.cumsum(sizes)].astype(np.intp)
    return np.vstack([ll[:1], *(c[1:] for c in chains)]), bends, left


def antimeridian_lat(p: NDArray[np.float64], q: NDArray[np.float64]) -> float:
    """The latitude where the geodesic from ``p`` to ``q`` (lon/lat, across ±180°) crosses it."""
    az, _, dist = GEOD.inv(p[0], p[1], q[0], q[1])
    side = 180.0 if p[0] > 0 else -180.0
    lo, hi = 0.0, float(dist)
    lat = float(p[1])
    for _ in range(60):  # to well under a millimetre on any geodesic
        mid = (lo + hi) / 2.0
        lon, lat, _ = GEOD.fwd(p[0], p[1], az, mid)
        if (lon > 0) == (side > 0):  # not yet across: the short way from p never crosses 0° too
            lo = mid
        else:
            hi = mid
    return float(lat)
