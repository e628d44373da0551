"""STON as a reader of the paper would first write it: pure Python, one
processor at a time, every obstacle tested against every triangle.

This is the baseline of ``bench_tighten.py``.  It follows the paper's update
rules (midpoint for an empty triangle, eq. 4 toward a single obstacle, the
hull extension for several) with plain floating point and no index.  It is
deliberately naive, so it is not used anywhere but in the benchmark.
"""

from __future__ import annotations

import math
import time


def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _in_triangle(a, b, c, p):
    d1, d2, d3 = _cross(a, b, p), _cross(b, c, p), _cross(c, a, p)
    neg = d1 < 0 or d2 < 0 or d3 < 0
    pos = d1 > 0 or d2 > 0 or d3 > 0
    return not (neg and pos)


def _hull_chain(a, c, pts, side):
    """Vertices of conv({a, c} + pts) strictly on ``side`` of a-c, from a to c."""
    cand = sorted({tuple(p) for p in pts if _cross(a, c, p) * side > 0})
    if not cand:
        return []
    chain = [tuple(a)]
    rest = sorted(cand, key=lambda p: (p[0] - a[0]) * (c[0] - a[0]) + (p[1] - a[1]) * (c[1] - a[1]))
    for p in [*rest, tuple(c)]:
        while len(chain) >= 2 and _cross(chain[-2], chain[-1], p) * side >= 0:
            chain.pop()
        chain.append(p)
    return chain[1:-1]


def tighten(route, obstacles, *, beta=0.01, T=5000.0, epsilon=1e-5, max_sweeps=10**6, budget_s=None):
    q = [tuple(map(float, p)) for p in route]
    obs = [tuple(map(float, p)) for p in obstacles]
    xs = [p[0] for p in obs] or [0.0]
    ys = [p[1] for p in obs] or [0.0]
    tol = epsilon * max(max(xs) - min(xs), max(ys) - min(ys), 1e-300)
    stop = None if budget_s is None else time.perf_counter() + budget_s
    sweeps = 0
    while sweeps < max_sweeps:
        sweeps += 1
        alpha = beta * (1.0 + sweeps / T)
        moved = 0.0
        m = 1
        while m < len(q) - 1:
            a, b, c = q[m - 1], q[m], q[m + 1]
            inside = [p for p in obs if _in_triangle(a, b, c, p)]
            if not inside:
                new = ((a[0] + c[0]) / 2, (a[1] + c[1]) / 2)
            elif len(inside) == 1:
                p = inside[0]
                new = (b[0] + alpha * (p[0] - b[0]), b[1] + alpha * (p[1] - b[1]))
            else:
                side = 1 if _cross(a, c, b) > 0 else -1
                chain = _hull_chain(a, c, inside, side)
                if chain:
                    # The naive nudge toward the old processor.
                    nudged = [(v[0] + 1e-9 * (b[0] - v[0]), v[1] + 1e-9 * (b[1] - v[1])) for v in chain]
                    q[m : m + 1] = nudged
                    moved = max(moved, math.dist(b, nudged[0]))
                    m += len(nudged)
                    continue
                new = b
            moved = max(moved, math.dist(b, new))
            q[m] = new
            m += 1
        if moved < tol or (stop is not None and time.perf_counter() > stop):
            break
    length = sum(math.dist(q[i], q[i + 1]) for i in range(len(q) - 1))
    return q, length, sweeps, moved < tol
