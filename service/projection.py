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
from dataclasses import dataclass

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


def choose(crs: CRS, coords: NDArray[np.float64]) -> Working:
    """The working CRS for ``coords`` given in ``crs``."""
    if crs.is_projected:
        unit = crs.axis_info[0].unit_conversion_factor if crs.axis_info else 1.0
        return Working(crs, crs, None, float(unit))
    lon, lat = np.radians(coords[:, 0]), np.radians(coords[:, 1])
    v = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)]).mean(axis=0)
    norm = float(np.linalg.norm(v))
    if norm < 1e-9:  # points spread evenly over the globe: any centre will do
        lat0, lon0 = 0.0, 0.0
    else:
        lat0 = math.degrees(math.asin(max(-1.0, min(1.0, v[2] / norm))))
        lon0 = math.degrees(math.atan2(v[1], v[0]))
    ell = crs.ellipsoid
    a = ell.semi_major_metre if ell else 6378137.0
    rf = ell.inverse_flattening if ell and ell.inverse_flattening else 298.257223563
    label = (
        f"+proj=aeqd +lat_0={lat0:.10f} +lon_0={lon0:.10f} +x_0=0 +y_0=0 +a={a} +rf={rf} +units=m +no_defs"
    )
    working = CRS.from_proj4(label)
    # Transform in the request CRS's own geographic frame: no datum shift.
    tr = Transformer.from_crs(crs, working, always_xy=True)
    return Working(crs, working, tr, 1.0, label)


def check_finite(xy: NDArray[np.float64], ptr_of: list[tuple[int, str]], what: str) -> None:
    """422 naming the first coordinate that projected to inf or NaN.

    ``ptr_of`` lists (start row, pointer prefix) of each source array in ``xy``.
    """
    bad = np.nonzero(~np.all(np.isfinite(xy), axis=1))[0]
    if len(bad):
        i = int(bad[0])
        start, ptr = max((s, p) for s, p in ptr_of if s <= i)
        raise invalid(ptr.format(i - start), f"this {what} cannot be projected to the working CRS")
