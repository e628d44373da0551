"""Tighten: the default schedule against the paper's, the exact reference and
a literal pure-Python STON, on a 200-vertex wiggly route; then the rows of
``bench_small.py``, the small and winding routes, against the exact funnel.

Run ``make bench`` or ``python bench/bench_tighten.py [--quick]``.  Prints two
Markdown tables and writes ``bench/results/tighten.json`` and ``small.json``.
"""

from __future__ import annotations

import argparse
import time

import bench_small
import literal_ston
from _common import obstacles, table, timed, wiggly_route, write

from ston_core import tighten
from ston_core.errors import StonError
from ston_core.reference import Reference, shortest_homotopic_path


def _homotopic(route, obs, path) -> bool:
    ref = Reference(obs, route)
    try:
        return ref.signature(path) == ref.signature(route)
    except StonError:  # the path runs through an obstacle
        return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small cases and short budgets")
    ap.add_argument("--budget", type=float, default=60.0, help="seconds for each slow column")
    args = ap.parse_args()
    cases = [("uniform", 1000), ("uniform", 10_000), ("uniform", 100_000), ("clustered", 10_000)]
    if args.quick:
        cases, args.budget = [("uniform", 1000), ("clustered", 1000)], 5.0
    route = wiggly_route()
    rows = []
    for kind, n in cases:
        obs = obstacles(kind, n)
        (_, exact), t_ref = timed(shortest_homotopic_path, route, obs)
        tighten(route, obs)  # warm caches and imports once
        fast, t_fast = timed(tighten, route, obs)
        paper, t_paper = timed(tighten, route, obs, schedule="paper", deadline=time.monotonic() + args.budget)
        (lit_path, lit_len, lit_sweeps, lit_conv), t_lit = timed(
            literal_ston.tighten, route, obs, budget_s=args.budget
        )
        rows.append(
            {
                "obstacles": f"{kind} {n}",
                "exact_s": t_ref,
                "default_s": t_fast,
                "default_sweeps": fast.sweeps,
                "default_len/exact-1": fast.length / exact - 1,
                "default/exact_time": t_fast / t_ref,
                "paper_s": t_paper,
                "paper_sweeps": paper.sweeps,
                "paper_stop": paper.stop_reason,
                "paper_len/exact-1": paper.length / exact - 1,
                "literal_s": t_lit,
                "literal_sweeps": lit_sweeps,
                "literal_stop": "converged" if lit_conv else "budget",
                "literal_len/exact-1": lit_len / exact - 1,
                "literal_homotopic": _homotopic(route, obs, lit_path),
            }
        )
        print(f"done {kind} {n}", flush=True)
    cols = list(rows[0])
    print(table(rows, cols))
    path = write("tighten", rows, budget_s=args.budget, route_vertices=len(route))
    print(f"wrote {path}")
    small = bench_small.measure(bench_small.cases(args.quick))
    print(table(small, list(small[0])))
    print(f"wrote {write('small', small)}")


if __name__ == "__main__":
    main()
