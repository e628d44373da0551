"""Small synthetic cities for the layer tests: blocks of row houses with shared walls."""

from __future__ import annotations

import numpy as np
import orjson
import shapely

from service.layers.model import Prepared, prepare


def houses(
    n_side: int, *, lon0: float = 13.4, lat0: float = 52.5, size: float = 1e-4, tag: str = "h"
) -> Prepared:
    """n_side^2 houses in rows; each row's houses share their side walls."""
    i, j = np.meshgrid(np.arange(n_side), np.arange(n_side))
    x = lon0 + i.ravel() * size
    y = lat0 + j.ravel() * size * 2  # a street between rows
    g = shapely.box(x, y, x + size, y + size)
    ids = [f"{tag}{k}" for k in range(len(g))]
    props = [orjson.dumps({"row": int(r), "tag": tag}) for r in j.ravel()]
    return prepare(g, ids, props, lambda k: f"/features/{k}", 10**7)


def feature_collection(p: Prepared) -> dict:
    return {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "id": i,
                "properties": orjson.loads(pr),
                "geometry": orjson.loads(shapely.to_geojson(g)),
            }
            for g, i, pr in zip(p.geoms, p.ids, p.props, strict=True)
        ],
    }
