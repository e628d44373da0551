"""The paper's two experiments (figs. 13 and 14), with ``schedule="paper"``.

1. Sweeps to convergence against the number of processors (30, 59, 88, 117,
   146, 175) at beta = 1e-2.
2. Sweeps to convergence against beta (1e-4 to 0.2) for 30 and 175 processors.

Each on three data sets: scattered points, clustered points and sampled
building outlines (the paper's structured environment).  Convergence is the
paper's epsilon = 0.001 % of the obstacles' extent.  A run that has not
converged within ``--max-sweeps`` or ``--budget`` seconds is reported as such.
Writes tables, ``bench/results/paper_*.json`` and PNGs.
"""

from __future__ import annotations

import argparse
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from _common import RESULTS, table, timed, write

from ston_core import tighten
from ston_core.reference import shortest_homotopic_path

PROCESSORS = [30, 59, 88, 117, 146, 175]
BETAS = [1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.2]


def datasets() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(13)
    scattered = rng.random((25, 2))
    centres = rng.random((4, 2)) * 0.6 + 0.2
    clustered = centres[rng.integers(0, 4, 80)] + 0.04 * rng.standard_normal((80, 2))
    t = np.linspace(0, 1, 10, endpoint=False)
    square = np.concatenate(
        [np.c_[t, 0 * t], np.c_[1 + 0 * t, t], np.c_[1 - t, 1 + 0 * t], np.c_[0 * t, 1 - t]]
    )
    outlines = np.vstack([square * 0.18 + [x, y] for x in (0.1, 0.41, 0.72) for y in (0.15, 0.6)])
    return {"scattered": scattered, "clustered": clustered, "outlines": outlines}


def route(k: int) -> np.ndarray:
    """A weaving route resampled to k evenly spaced processors."""
    x = np.linspace(-0.05, 1.05, 400)
    base = np.c_[x, 0.5 + 0.42 * np.sin(x * 17.0)]
    seg = np.hypot(*np.diff(base, axis=0).T)
    s = np.concatenate([[0], np.cumsum(seg)])
    u = np.linspace(0, s[-1], k)
    return np.c_[np.interp(u, s, base[:, 0]), np.interp(u, s, base[:, 1])]


def run(obs, k, beta, args) -> dict:
    r_ = route(k)
    _, exact = shortest_homotopic_path(r_, obs)
    res, secs = timed(
        tighten,
        r_,
        obs,
        schedule="paper",
        beta=beta,
        max_sweeps=args.max_sweeps,
        deadline=time.monotonic() + args.budget,
    )
    return {
        "processors": k,
        "beta": beta,
        "sweeps": res.sweeps,
        "sweeps/processor": res.sweeps / k,
        "converged": res.converged,
        "stop": res.stop_reason,
        "length/exact-1": res.length / exact - 1,
        "seconds": secs,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--budget", type=float, default=10.0, help="seconds per run")
    ap.add_argument("--max-sweeps", type=int, default=20000)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    procs, betas, ks = PROCESSORS, BETAS, [30, 175]
    if args.quick:
        procs, betas, ks, args.budget = [30, 88], [1e-2, 0.1], [30], 3.0
    sets = datasets()
    by_k, by_beta = [], []
    for name, obs in sets.items():
        for k in procs:
            by_k.append({"data": name, **run(obs, k, 1e-2, args)})
        for k in ks:
            for b in betas:
                by_beta.append({"data": name, **run(obs, k, b, args)})
        print(f"done {name}", flush=True)
    print("\nSweeps to convergence against processors (beta = 0.01)\n")
    print(table(by_k, list(by_k[0])))
    print("\nSweeps to convergence against beta\n")
    print(table(by_beta, list(by_beta[0])))
    write("paper_processors", by_k, budget_s=args.budget, max_sweeps=args.max_sweeps)
    write("paper_beta", by_beta, budget_s=args.budget, max_sweeps=args.max_sweeps)

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name in sets:
        rows = [r for r in by_k if r["data"] == name]
        ax[0].plot([r["processors"] for r in rows], [r["sweeps/processor"] for r in rows], "o-", label=name)
    ax[0].set(xlabel="processors", ylabel="sweeps per processor", title="Fig. 13: beta = 0.01")
    ax[0].legend()
    for name in sets:
        for k in ks:
            rows = [r for r in by_beta if r["data"] == name and r["processors"] == k]
            ax[1].loglog([r["beta"] for r in rows], [r["sweeps"] for r in rows], "o-", label=f"{name}, {k}")
    ax[1].set(xlabel="beta", ylabel="sweeps to convergence", title="Fig. 14")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    out = RESULTS / "paper_experiments.png"
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
