"""Obstacles, the initial path, chosen sweeps and the final path of an answer, as in the paper's figures.

:func:`draw` takes an answer and an axes, as ``scipy.spatial.convex_hull_plot_2d``
does; writing the file is the caller's (``ston plot`` saves a PNG).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


def _geometries(obj: Any) -> list[dict[str, Any]]:
    """Every geometry in any GeoJSON object."""
    if not isinstance(obj, dict):
        return []
    t = obj.get("type")
    if t == "FeatureCollection":
        return [g for f in obj.get("features") or [] for g in _geometries(f)]
    if t == "Feature":
        return _geometries(obj.get("geometry"))
    if t == "GeometryCollection":
        return [g for sub in obj.get("geometries") or [] for g in _geometries(sub)]
    return [obj] if "coordinates" in obj else []


def _draw_obstacles(ax: Any, obj: Any) -> None:
    from matplotlib.patches import Polygon as Patch

    for g in _geometries(obj):
        t, c = g["type"], g["coordinates"]
        if t == "Point":
            ax.plot([c[0]], [c[1]], "o", color="#333", ms=3, zorder=3)
        elif t == "MultiPoint" and c:
            a = np.asarray(c)[:, :2]
            ax.plot(a[:, 0], a[:, 1], "o", color="#333", ms=3, zorder=3)
        elif t in ("LineString", "MultiLineString"):
            for line in [c] if t == "LineString" else c:
                a = np.asarray(line)[:, :2]
                ax.plot(a[:, 0], a[:, 1], "-", color="#333", lw=1.5, zorder=3)
        elif t in ("Polygon", "MultiPolygon"):
            for poly in [c] if t == "Polygon" else c:
                for k, ring in enumerate(poly):
                    a = np.asarray(ring)[:, :2]
                    ax.add_patch(
                        Patch(a, closed=True, fc="white" if k else "#bbb", ec="#555", lw=0.8, zorder=2)
                    )


def _lines(geom: dict[str, Any]) -> list[np.ndarray]:
    c = geom["coordinates"]
    if geom["type"] in ("LineString",):
        return [np.asarray(c)]
    if geom["type"] in ("MultiLineString", "Polygon"):
        return [np.asarray(p) for p in c]
    return [np.asarray(r) for poly in c for r in poly]


def _clearance_band(ax: Any, lines: list[np.ndarray], clearance_m: float, crs: Any) -> None:
    """The band within clearance_m of the path, on the ground: buffered in a
    local AEQD on WGS 84 and drawn back in the plot's CRS."""
    import shapely
    from matplotlib.patches import Polygon as Patch
    from pyproj import Transformer

    from ..geo.projection import to_wgs84

    t = to_wgs84(crs)
    for line in lines:
        ll = line[:, :2] if t is None else np.column_stack(t.transform(line[:, 0], line[:, 1]))
        lon0, lat0 = ll.mean(axis=0)
        aeqd = Transformer.from_crs(
            4326, f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +ellps=WGS84", always_xy=True
        )
        xy = np.column_stack(aeqd.transform(ll[:, 0], ll[:, 1]))
        band = shapely.LineString(xy).buffer(clearance_m)
        for ring in [band.exterior, *band.interiors]:
            rc = np.asarray(ring.coords)
            bx, by = aeqd.transform(rc[:, 0], rc[:, 1], direction="INVERSE")
            if t is not None:
                bx, by = t.transform(bx, by, direction="INVERSE")
            # Filled and outlined: a band of a few metres on a map of hundreds still shows as its edges.
            ax.add_patch(
                Patch(
                    np.column_stack([bx, by]),
                    closed=True,
                    fc=(0.84, 0.15, 0.16, 0.3),
                    ec="#d62728",
                    lw=0.6,
                    ls="--",
                    zorder=5,
                    gid="clearance",
                )
            )
    ax.plot([], [], "s", color="#d62728", alpha=0.4, label=f"clearance {clearance_m:g} m")


def _nice(length: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``length``."""
    k = math.floor(math.log10(length))
    return max(m * 10.0**k for m in (1, 2, 5) if m * 10.0**k <= length)


def _scale_bar(ax: Any, crs: Any) -> None:
    """A bar of a round length on the ground, at the middle of the map, about a fifth of its width."""
    from matplotlib.patches import Rectangle
    from pyproj import Geod, Transformer

    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    xm, ym = (x0 + x1) / 2, (y0 + y1) / 2
    d = (x1 - x0) / 10
    ends = np.array([[xm - d / 2, ym], [xm + d / 2, ym]])
    if not crs.is_geographic:
        to = Transformer.from_crs(crs, crs.geodetic_crs or 4326, always_xy=True)
        lon, lat = to.transform(ends[:, 0], ends[:, 1])
    else:
        lon, lat = ends[:, 0], ends[:, 1]
    per_unit = Geod(ellps="WGS84").inv(lon[0], lat[0], lon[1], lat[1])[2] / d  # ground metres per x unit
    if not per_unit > 0:
        return
    metres = _nice((x1 - x0) * per_unit / 5)
    width = metres / per_unit
    left, bottom, h = x0 + (x1 - x0) * 0.04, y0 + (y1 - y0) * 0.05, (y1 - y0) * 0.015
    pad = (x1 - x0) * 0.012
    # On a white card, above the data, so points under it do not hide it.
    ax.add_patch(
        Rectangle(
            (left - pad, bottom - pad),
            width + 2 * pad,
            (y1 - y0) * 0.12,
            fc="white",
            ec="#888",
            lw=0.5,
            alpha=0.9,
            zorder=8,
        )
    )
    ax.add_patch(
        Rectangle((left, bottom), width, h, fc="black", ec="black", lw=0.5, zorder=9, gid="scale bar")
    )
    label = f"{metres / 1000:g} km" if metres >= 1000 else f"{metres:g} m"
    ax.text(
        left + width / 2,
        bottom + 1.8 * h,
        label,
        ha="center",
        va="bottom",
        fontsize=8,
        zorder=9,
        gid="scale label",
    )


def _axes_labels(ax: Any, crs: Any) -> None:
    """The axes in the CRS's own terms: longitude and latitude in degrees, or its easting and
    northing (or whatever its axes are called) in its unit, with round ticks that do not overlap."""
    from matplotlib.ticker import MaxNLocator

    if crs.is_geographic:
        ax.set_xlabel("longitude (°)")
        ax.set_ylabel("latitude (°)")
    else:
        axes = {a.direction: a for a in crs.axis_info}
        east, north = axes.get("east"), axes.get("north")
        for set_label, a, word in ((ax.set_xlabel, east, "easting"), (ax.set_ylabel, north, "northing")):
            unit = a.unit_name if a is not None else "metre"
            name = (a.name.lower() if a is not None else word) or word
            set_label(f"{name} ({'m' if unit == 'metre' else unit}), {crs.to_string()}")
    ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
    ax.ticklabel_format(useOffset=False, style="plain")


@dataclass(frozen=True)
class _Answer:
    """What a figure shows of an answer, whichever form it came in."""

    lines: list[np.ndarray]  # the final path, or the hull's ring
    is_hull: bool
    snapshots: list[tuple[int, np.ndarray]]  # (sweep, string)
    crs: Any  # a pyproj CRS, or None for the core's plane coordinates
    summary: str


def _answer(result: Any) -> _Answer:
    """A service answer (a GeoJSON Feature) or a core result, as :class:`_Answer`."""
    import ston_core

    if isinstance(result, ston_core.TightenResult):
        snaps = sorted(result.snapshots.items())
        text = f"{result.input_length:,.4g} → {result.length:,.4g} in {result.sweeps} sweeps"
        return _Answer([np.asarray(result.path)], False, snaps, None, text)
    if isinstance(result, ston_core.HullResult):
        ring = np.vstack([result.vertices, result.vertices[:1]])
        snaps = sorted(result.snapshots.items())
        text = f"area {result.area:,.4g}, {len(result.vertices)} vertices, {result.sweeps} sweeps"
        return _Answer([ring], True, snaps, None, text)
    from pyproj import CRS

    props = result["properties"]
    diag = props["diagnostics"]
    is_hull = result["geometry"]["type"] in ("Polygon", "MultiPolygon")
    snaps = [(s["sweep"], np.asarray(s["coordinates"])) for s in diag.get("snapshots") or []]
    if is_hull:
        text = f"area {props['area_m2']:,.0f} m², {diag['vertices']} vertices, {diag['sweeps']} sweeps"
    else:
        text = f"{props['input_length_m']:,.1f} m → {props['length_m']:,.1f} m in {diag['sweeps']} sweeps"
    return _Answer(_lines(result["geometry"]), is_hull, snaps, CRS.from_user_input(diag["crs"]), text)


def _draw_points(ax: Any, points: Any) -> None:
    a = np.asarray(points, dtype=float).reshape(-1, 2)
    ax.plot(a[:, 0], a[:, 1], "o", color="#333", ms=3, zorder=3)


def draw(
    result: Any,
    ax: Any = None,
    *,
    obstacles: Any = None,
    route: Any = None,
    clearance_m: float | None = None,
    title: str | None = None,
) -> Any:
    """Draw an answer as the paper's figures do, on ``ax`` (a new figure's when None); returns ``ax``.

    ``result`` is what tighten, smooth or hull answered: the service's GeoJSON
    Feature (a hull when its geometry is a polygon), or the core's
    :class:`~ston_core.TightenResult` or :class:`~ston_core.HullResult`.
    ``obstacles`` is what it ran among: GeoJSON, or for a core result its
    obstacle points as an (n, 2) array; ``route`` the route it started from
    (GeoJSON, or an array).  The snapshots are drawn coloured by sweep, and
    smooth's ``clearance_m`` as a band on the ground.  A service answer's
    axes are labelled in its CRS, with a scale bar in metres on the ground.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    a = _answer(result)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5.5), dpi=120)
    fig = ax.figure
    if obstacles is not None:
        if isinstance(obstacles, dict):
            _draw_obstacles(ax, obstacles)
        else:
            _draw_points(ax, obstacles)
    if route is not None:
        r = np.asarray(_geometries(route)[0]["coordinates"] if isinstance(route, dict) else route)[:, :2]
        ax.plot(r[:, 0], r[:, 1], "--", color="#1f77b4", lw=1.2, label="initial path", zorder=4)
    if a.snapshots:
        from matplotlib import cm, colors
        from matplotlib.ticker import MaxNLocator

        sweeps = [k for k, _ in a.snapshots]
        norm = colors.Normalize(vmin=min(sweeps), vmax=max(max(sweeps), min(sweeps) + 1))
        cmap = matplotlib.colormaps["viridis"]
        for sweep, string in a.snapshots:
            line = np.vstack([string, string[:1]]) if a.is_hull else string
            ax.plot(line[:, 0], line[:, 1], "-", color=cmap(norm(sweep)), lw=0.7, alpha=0.8, zorder=4)
        bar = fig.colorbar(
            cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.035, pad=0.02, shrink=0.75
        )
        bar.set_label("sweep", fontsize=8)
        bar.locator = MaxNLocator(integer=True, nbins=6)  # sweeps are whole numbers
        bar.update_ticks()
        bar.ax.tick_params(labelsize=7)
    if clearance_m and a.crs is not None:
        _clearance_band(ax, a.lines, float(clearance_m), a.crs)
    for k, line in enumerate(a.lines):
        label = ("hull" if a.is_hull else "final path") if k == 0 else None
        ax.plot(line[:, 0], line[:, 1], "-", color="#d62728", lw=2.0, label=label, zorder=6)
    if a.crs is not None and a.crs.is_geographic:
        mid = float(np.mean(ax.get_ylim()))
        ax.set_aspect(1.0 / max(math.cos(math.radians(mid)), 1e-6))
    else:
        ax.set_aspect("equal")
    if a.crs is not None:
        _axes_labels(ax, a.crs)
    ax.set_title((title + "\n" if title else "") + a.summary, fontsize=10)
    # Outside the data, under the axes.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8, frameon=False)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    if a.crs is not None:
        ax.autoscale(False)  # the scale bar is drawn on the map as it is, not the map widened for it
        _scale_bar(ax, a.crs)
    return ax
