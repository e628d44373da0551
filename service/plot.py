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
            ax.add_patch(
                Patch(np.column_stack([bx, by]), closed=True, fc="#d62728", ec="none", alpha=0.12, zorder=5)
            )
    ax.plot([], [], "s", color="#d62728", alpha=0.25, label=f"clearance {clearance_m:g} m")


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

    diag = feature["properties"]["diagnostics"]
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
        bar.ax.tick_params(labelsize=7)
    final = _lines(feature["geometry"])
    if clearance_m:
        _clearance_band(ax, final, float(clearance_m), diag["crs"])
    for k, line in enumerate(final):
        label = ("hull" if is_hull else "final path") if k == 0 else None
        ax.plot(line[:, 0], line[:, 1], "-", color="#d62728", lw=2.0, label=label, zorder=6)
    geographic = "4326" in diag["crs"] or "+proj=gnom" in diag["working_crs"]
    if geographic:
        mid = float(np.mean(ax.get_ylim()))
        ax.set_aspect(1.0 / max(math.cos(math.radians(mid)), 1e-6))
        ax.set_xlabel("longitude")
        ax.set_ylabel("latitude")
    else:
        ax.set_aspect("equal")
    props = feature["properties"]
    if is_hull:
        sub = f"area {props['area_m2']:,.0f} m², {diag['vertices']} vertices, {diag['sweeps']} sweeps"
    else:
        sub = f"{props['input_length_m']:,.1f} m → {props['length_m']:,.1f} m in {diag['sweeps']} sweeps"
    ax.set_title((title + "\n" if title else "") + sub, fontsize=10)
    # Outside the data, under the axes.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, fontsize=8, frameon=False)
    ax.ticklabel_format(useOffset=False)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    try:
        fig.savefig(output)
    finally:
        plt.close(fig)
