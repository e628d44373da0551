"""Tighten at the sizes map clients send most, against the exact funnel.

Rows: a 200-vertex route among 1e3 obstacles; routes winding 1 to 10 times
around a cluster of 300; and 1e4 to 1e6 obstacles, to see that nothing was
lost where the core already wins.  Each pair is timed side by side, the two
interleaved, and the best of the repeats is kept (noise only
ever adds time, so the minimum is the steadiest estimate, as timeit advises).

Run ``python bench/bench_small.py [--quick] [--profile ROW]``.  Prints a
Markdown table and writes ``bench/results/small.json``; ``--profile`` prints
where the time of one row's tighten goes instead.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np
from _common import obstacles, table, wiggly_route, write

from ston_core import tighten
from ston_core.reference import shortest_homotopic_path


def winding(turns: int, n: int = 300, vertices_per_turn: int = 40, seed: int = 1):
    """A route that winds ``turns`` times around a disc of ``n`` obstacles, from left to right."""
    rng = np.random.default_rng(seed)
    r = np.sqrt(rng.random(n))
    a = rng.random(n) * 2 * np.pi
    obs = np.c_[r * np.cos(a), r * np.sin(a)]
    k = turns * vertices_per_turn + 1
    t = np.linspace(np.pi, np.pi + 2 * np.pi * turns + np.pi, k + vertices_per_turn // 2)
    rad = np.linspace(2.5, 1.5, len(t))  # a spiral, well clear of the disc
    route = np.c_[rad * np.cos(t), rad * np.sin(t)]
    return np.vstack([[-4.0, 0.0], route, [4.0, 0.0]]), obs


def cases(quick: bool):
    rows = [("wiggly 200 / uniform 1e3", wiggly_route(), obstacles("uniform", 1000), 15)]
    for turns in (1, 2, 5, 10):
        route, obs = winding(turns)
        rows.append((f"winding x{turns} / 300", route, obs, 15))
    if not quick:
        for n, reps in ((10_000, 3), (100_000, 1), (1_000_000, 1)):
            rows.append((f"wiggly 200 / uniform {n:.0e}", wiggly_route(), obstacles("uniform", n), reps))
    return rows


def _time(fn, *args, **kw):
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="only the small rows")
    ap.add_argument("--profile", help="profile the tighten of the row whose name starts with this")
    args = ap.parse_args()
    if args.profile:
        name, route, obs, _ = next(c for c in cases(False) if c[0].startswith(args.profile))
        tighten(route, obs)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(5):
            tighten(route, obs)
        prof.disable()
        print(f"{name}: 5 runs")
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
        return
    rows = measure(cases(args.quick))
    print(table(rows, list(rows[0])))
    print(f"wrote {write('small', rows)}")


def measure(rows_in) -> list[dict]:
    """Each case's tighten and exact funnel, timed side by side (also run by bench_tighten.py)."""
    rows = []
    for name, route, obs, reps in rows_in:
        tighten(route, obs)  # warm imports and caches once
        t_ston, t_exact = [], []
        for _ in range(reps):
            res, t = _time(tighten, route, obs)
            t_ston.append(t)
            (_, exact), t = _time(shortest_homotopic_path, route, obs)
            t_exact.append(t)
        ston_s, exact_s = min(t_ston), min(t_exact)
        rows.append(
            {
                "case": name,
                "route_vertices": len(route),
                "obstacles": len(obs),
                "exact_s": exact_s,
                "ston_s": ston_s,
                "ston/exact": ston_s / exact_s,
                "sweeps": res.sweeps,
                "len/exact-1": res.length / exact - 1,
                "repeats": reps,
            }
        )
        print(f"done {name}", flush=True)
    return rows


if __name__ == "__main__":
    main()
