"""Obstacles, the initial path, chosen sweeps and the final path of an answer, as in the paper's figures."""

from __future__ import annotations

import math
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


def _clearance_band(ax: Any, lines: list[np.ndarray], clearance_m: float, crs_text: str) -> None:
    """The band within clearance_m of the path, on the ground: buffered in a
    local AEQD on WGS 84 and drawn back in the plot's CRS."""
    import shapely
    from matplotlib.patches import Polygon as Patch
    from pyproj import CRS, Transformer

    from .projection import to_wgs84

    t = to_wgs84(CRS.from_user_input(crs_text))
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


def draw(
    feature: dict[str, Any],
    obstacles: Any,
    output: str,
    *,
    route: Any = None,
    clearance_m: float | None = None,
    title: str | None = None,
) -> None:
    """Draw an answer of the service as the paper's figures do, to the PNG ``output``.

    ``feature`` is what tighten, smooth or hull answered (a hull when its
    geometry is a polygon); ``obstacles`` the GeoJSON it ran among (the points,
    for a hull) and ``route`` the route it started from.  The snapshots in its
    diagnostics are drawn coloured by sweep, and smooth's ``clearance_m`` as a
    band on the ground.  Raises OSError when the file cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = figure(feature, obstacles, route=route, clearance_m=clearance_m, title=title)
    try:
        fig.savefig(output)
    finally:
        plt.close(fig)


def figure(
    feature: dict[str, Any],
    obstacles: Any,
    *,
    route: Any = None,
    clearance_m: float | None = None,
    title: str | None = None,
) -> Any:
    """The figure :func:`draw` saves, for a caller to show or change."""
    import matplotlib
    import matplotlib.pyplot as plt
    from pyproj import CRS

    diag = feature["properties"]["diagnostics"]
    crs = CRS.from_user_input(diag["crs"])
    is_hull = feature["geometry"]["type"] in ("Polygon", "MultiPolygon")

    fig, ax = plt.subplots(figsize=(7, 5.5), dpi=120)
    _draw_obstacles(ax, obstacles)
    if route is not None:
        r = np.asarray(_geometries(route)[0]["coordinates"])[:, :2]
        ax.plot(r[:, 0], r[:, 1], "--", color="#1f77b4", lw=1.2, label="initial path", zorder=4)
    snaps = diag.get("snapshots") or []
    if snaps:
        from matplotlib import cm, colors

        sweeps = [s["sweep"] for s in snaps]
        norm = colors.Normalize(vmin=min(sweeps), vmax=max(max(sweeps), min(sweeps) + 1))
        cmap = matplotlib.colormaps["viridis"]
        for snap in snaps:
            a = np.asarray(snap["coordinates"])
            if is_hull:
                a = np.vstack([a, a[:1]])
            ax.plot(a[:, 0], a[:, 1], "-", color=cmap(norm(snap["sweep"])), lw=0.7, alpha=0.8, zorder=4)
        bar = fig.colorbar(
            cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.035, pad=0.02, shrink=0.75
        )
        bar.set_label("sweep", fontsize=8)
        from matplotlib.ticker import MaxNLocator

        bar.locator = MaxNLocator(integer=True, nbins=6)  # sweeps are whole numbers
        bar.update_ticks()
        bar.ax.tick_params(labelsize=7)
    final = _lines(feature["geometry"])
    if clearance_m:
        _clearance_band(ax, final, float(clearance_m), diag["crs"])
    for k, line in enumerate(final):
        label = ("hull" if is_hull else "final path") if k == 0 else None
        ax.plot(line[:, 0], line[:, 1], "-", color="#d62728", lw=2.0, label=label, zorder=6)
    if crs.is_geographic:
        mid = float(np.mean(ax.get_ylim()))
        ax.set_aspect(1.0 / max(math.cos(math.radians(mid)), 1e-6))
    else:
        ax.set_aspect("equal")
    _axes_labels(ax, crs)
    props = feature["properties"]
    if is_hull:
        sub = f"area {props['area_m2']:,.0f} m², {diag['vertices']} vertices, {diag['sweeps']} sweeps"
    else:
        sub = f"{props['input_length_m']:,.1f} m → {props['length_m']:,.1f} m in {diag['sweeps']} sweeps"
    ax.set_title((title + "\n" if title else "") + sub, fontsize=10)
    # Outside the data, under the axes.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8, frameon=False)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    ax.autoscale(False)  # the scale bar is drawn on the map as it is, not the map widened for it
    _scale_bar(ax, crs)
    return fig
