"""The metric working CRS, and transforms to it and back.

Geographic input (lon/lat in any datum) is projected to an azimuthal
equidistant projection centred on the data's spherical centroid (the mean of
the points as unit vectors).  We chose it over UTM because it needs no
special cases: it is defined everywhere, including across the antimeridian
and at the poles, where UTM zones break down; distances from the centre are
true and distortion over the extent of a route request (tens of kilometres)
is a few parts per million.  Projected CRSs are used as they are, with
coordinates scaled to metres when their unit is not the metre (US feet, say).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from .problems import invalid


@dataclass(frozen=True)
class Working:
    """How coordinates in the request CRS map to the metric working plane."""

    crs: CRS
    working: CRS
    transformer: Transformer | None  # None: a projected CRS, only scaled
    scale: float  # metres per unit of a projected CRS
    label: str = ""

    @property
    def geographic(self) -> bool:
        return self.transformer is not None

    def name(self) -> str:
        if self.transformer is None:
            return self.working.to_string() if self.scale == 1.0 else f"{self.working.to_string()} in metres"
        return self.label

    def forward(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.transformer is None:
            return xy * self.scale if self.scale != 1.0 else xy.copy()
        x, y = self.transformer.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    def inverse(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.transformer is None:
            return xy / self.scale if self.scale != 1.0 else xy.copy()
        x, y = self.transformer.transform(xy[:, 0], xy[:, 1], direction="INVERSE")
        return np.column_stack([x, y])


def parse_crs(text: object) -> CRS:
    if not isinstance(text, str) or not text.strip():
        raise invalid("/crs", "must be a CRS string such as 'EPSG:4326'")
    try:
        crs = CRS.from_user_input(text)
    except CRSError as e:
        raise invalid("/crs", f"unknown CRS {text!r}: {e}", "Unknown CRS") from None
    if not (crs.is_geographic or crs.is_projected):
        raise invalid("/crs", f"{text!r} is neither geographic nor projected", "Unsupported CRS")
    return crs


MAX_RADIUS_DEG = 90.0  # farthest a coordinate may lie from the AEQD centre


def choose(crs: CRS, coords: NDArray[np.float64], where: Callable[[int], str] | None = None) -> Working:
    """The working CRS for ``coords`` given in ``crs``.

    Refused with 422 naming the coordinate (``where`` gives its pointer):
    a projected coordinate far outside the CRS's area of use, and lon/lat
    data reaching more than 90 degrees from their centre, where a plane
    working CRS would distort lengths by more than half.
    """
    where = where or (lambda i: f"/{i}")
    if crs.is_projected:
        unit = crs.axis_info[0].unit_conversion_factor if crs.axis_info else 1.0
        _check_area_of_use(crs, coords, where)
        return Working(crs, crs, None, float(unit))
    # The centre in Greenwich radians, whatever the CRS's angular unit and prime meridian.
    axis = crs.axis_info[0] if crs.axis_info else None
    per_unit = axis.unit_conversion_factor if axis is not None else math.pi / 180.0
    pm = crs.prime_meridian
    pm_rad = float(pm.longitude) * float(pm.unit_conversion_factor) if pm is not None else 0.0
    lon, lat = coords[:, 0] * per_unit + pm_rad, coords[:, 1] * per_unit
    v = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)]).mean(axis=0)
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:  # points spread evenly over the globe: any centre will do
        lat0, lon0 = 0.0, 0.0
    else:
        lat0 = math.degrees(math.asin(max(-1.0, min(1.0, v[2] / norm))))
        lon0 = math.degrees(math.atan2(v[1], v[0]))
    c = np.array([math.cos(math.radians(lat0)) * math.cos(math.radians(lon0)),
                  math.cos(math.radians(lat0)) * math.sin(math.radians(lon0)),
                  math.sin(math.radians(lat0))])  # fmt: skip
    cosang = (np.cos(lat) * np.cos(lon)) * c[0] + (np.cos(lat) * np.sin(lon)) * c[1] + np.sin(lat) * c[2]
    far = int(np.argmin(cosang))
    if cosang[far] < math.cos(math.radians(MAX_RADIUS_DEG)) - 1e-12:
        ang = math.degrees(math.acos(max(-1.0, min(1.0, float(cosang[far])))))
        raise invalid(
            where(far),
            f"this coordinate lies {ang:.1f} degrees from the centre of the data "
            f"(lat {lat0:.4f}, lon {lon0:.4f}); a request may reach at most {MAX_RADIUS_DEG:.0f} degrees, "
            "beyond which no plane working CRS keeps lengths",
            "Coordinates cannot be projected",
        )
    ell = crs.ellipsoid
    a = ell.semi_major_metre if ell else 6378137.0
    rf = ell.inverse_flattening if ell and ell.inverse_flattening else 298.257223563
    label = (
        f"+proj=aeqd +lat_0={lat0:.10f} +lon_0={lon0:.10f} +x_0=0 +y_0=0 +a={a} +rf={rf} +units=m +no_defs"
    )
    working = CRS.from_proj4(label)
    # Transform in the request CRS's own geographic frame: no datum shift.
    tr = _to_aeqd(crs, label)
    return Working(crs, working, tr, 1.0, label)


@lru_cache(maxsize=64)
def _use_bounds(wkt: str) -> tuple[str, float, float, float, float] | None:
    """The area of use of a projected CRS, in its own coordinates (cached per CRS)."""
    crs = CRS.from_wkt(wkt)
    area = crs.area_of_use
    if area is None or crs.geodetic_crs is None:
        return None
    try:
        to = Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True)
        x0, y0, x1, y1 = to.transform_bounds(*area.bounds, densify_pts=21)
    except Exception:  # pragma: no cover - PROJ cannot bound this CRS: skip the check
        return None
    if not all(map(math.isfinite, (x0, y0, x1, y1))):
        return None
    return area.name, x0, y0, x1, y1


def _check_area_of_use(crs: CRS, xy: NDArray[np.float64], where: Callable[[int], str]) -> None:
    """422 for a projected coordinate far outside the CRS's area of use.

    The area of use is projected to the CRS and widened by its own size on
    every side: a UTM zone is often used a little beyond its edges, but a
    coordinate millions of kilometres out is an error in the request.
    """
    bounds = _use_bounds(crs.to_wkt())
    if bounds is None or len(xy) == 0:
        return
    name, x0, y0, x1, y1 = bounds
    wx, wy = x1 - x0, y1 - y0
    out = (xy[:, 0] < x0 - wx) | (xy[:, 0] > x1 + wx) | (xy[:, 1] < y0 - wy) | (xy[:, 1] > y1 + wy)
    if out.any():
        i = int(np.argmax(out))
        raise invalid(
            where(i),
            f"{xy[i].tolist()} is far outside the area of use of {crs.to_string()} "
            f"({name}: x {x0:.0f} to {x1:.0f}, y {y0:.0f} to {y1:.0f})",
            "Coordinates cannot be projected",
        )


def _to_aeqd(crs: CRS, label: str) -> Transformer:
    """lon/lat in ``crs`` to the AEQD plane ``label``.

    For the usual case (degrees, Greenwich) the transform is written as a PROJ
    pipeline, which builds about 100 times faster than ``from_crs`` and gives
    the same numbers; other units or prime meridians go through ``from_crs``.
    """
    axis = crs.axis_info[0] if crs.axis_info else None
    degrees = axis is not None and axis.unit_name == "degree"
    pm = crs.prime_meridian
    if degrees and pm is not None and pm.longitude == 0:
        steps = label.replace(" +no_defs", "")
        return Transformer.from_pipeline(
            f"+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step {steps}"
        )
    return Transformer.from_crs(crs, CRS.from_proj4(label), always_xy=True)


def check_finite(xy: NDArray[np.float64], where: Callable[[int], str], what: str) -> None:
    """422 naming the first row of ``xy`` that projected to inf or NaN; ``where`` gives its pointer."""
    bad = np.nonzero(~np.all(np.isfinite(xy), axis=1))[0]
    if len(bad):
        raise invalid(where(int(bad[0])), f"this {what} cannot be projected to the working CRS")
