"""The third-party planners, run in their own virtualenv (``make planners``).

extremitypathfinder 2.7.2 needs numpy < 2, and the service pins numpy 2, so
the two cannot share one environment.  ``bench_route.py`` writes the
obstacles and the start/goal pairs to a JSON file and runs this script in
``.venv-planners``; it answers set-up and query times and lengths as JSON.

``python bench/_planners.py epf|pyvisgraph IN.json OUT.json``
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import time


def epf(polys: list, pairs: list) -> dict:
    from extremitypathfinder import PolygonEnvironment

    xs = [x for p in polys for x, _ in p]
    ys = [y for p in polys for _, y in p]
    pad = 200.0
    x0, y0, x1, y1 = min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad
    env = PolygonEnvironment()
    t = time.perf_counter()
    env.store([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], polys, validate=False)
    env.prepare()
    setup = time.perf_counter() - t
    times, lengths = [], []
    for a, b in pairs:
        t = time.perf_counter()
        _path, length = env.find_shortest_path(tuple(a), tuple(b))
        times.append(time.perf_counter() - t)
        lengths.append(float(length))
    return {"setup_s": setup, "query_s": times, "lengths": lengths}


def pyvisgraph(polys: list, pairs: list) -> dict:
    import pyvisgraph as vg

    g = vg.VisGraph()
    t = time.perf_counter()
    g.build([[vg.Point(x, y) for x, y in p] for p in polys], status=False)
    setup = time.perf_counter() - t
    times, lengths = [], []
    for a, b in pairs:
        t = time.perf_counter()
        path = g.shortest_path(vg.Point(*a), vg.Point(*b))
        times.append(time.perf_counter() - t)
        lengths.append(sum(math.hypot(q.x - p.x, q.y - p.y) for p, q in itertools.pairwise(path)))
    return {"setup_s": setup, "query_s": times, "lengths": lengths}


if __name__ == "__main__":
    which, src, dst = sys.argv[1:4]
    doc = json.loads(open(src).read())
    out = {"epf": epf, "pyvisgraph": pyvisgraph}[which](doc["polygons"], doc["pairs"])
    with open(dst, "w") as f:
        json.dump(out, f)
