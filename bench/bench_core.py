"""The core alone: ``ston_core.tighten`` on real footprints, this tree against ``--before REV``.

Cases: Bubeneč's 144 footprints (all 1 406 vertices, EPSG:3857) with the
50-vertex street route of ``tests.datasets.bubenec_route``, and the same
route with 200 vertices.  Each tree runs in a process of its own, twice,
in turn (after, before, after, before), so a drift of the machine's load
falls on both; each run times every case ``--repeat`` times, the index
built in the timing as a caller of ``tighten`` with a raw array has it.
The cases are this tree's data, handed to both.

``python bench/bench_core.py [--before REV] [--repeat 30]`` prints a table
and writes ``bench/results/core.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def cases() -> dict[str, tuple[Any, Any]]:
    """Each case's route and obstacles (this tree's data, whichever core runs them)."""
    import numpy as np
    import shapely

    from tests import datasets

    buildings, _ = datasets.bubenec()
    rings = shapely.get_rings(buildings)
    verts = np.unique(np.vstack([shapely.get_coordinates(r)[:-1] for r in rings]), axis=0)
    return {
        name: (np.asarray(datasets.bubenec_route(vertices), dtype=float), verts)
        for name, vertices in (("bubenec", 50), ("bubenec-200", 200))
    }


def measure(data: str, repeat: int) -> dict[str, Any]:
    """Every case of the ``data`` file with this process's core: the times of ``repeat`` runs, and
    the answer's length."""
    import time

    import numpy as np

    import ston_core

    if hasattr(ston_core, "warm"):
        ston_core.warm()
    out: dict[str, Any] = {}
    with np.load(data) as z:
        names = sorted({k.rsplit("_", 1)[0] for k in z.files})
        for name in names:
            route, verts = z[f"{name}_route"], z[f"{name}_obstacles"]
            ston_core.tighten(route, verts)  # warm: imports, caches
            times = []
            for _ in range(repeat):
                t = time.perf_counter()
                res = ston_core.tighten(route, verts)
                times.append((time.perf_counter() - t) * 1e3)
            out[name] = {
                "obstacles": len(verts),
                "route_vertices": len(route),
                "ms": times,
                "sweeps": res.sweeps,
                "length": res.length,
            }
    return out


def _run(root: Path, data: Path, repeat: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        code = (
            f"import sys, json; sys.path[:0] = [{str(root)!r}, {str(HERE)!r}]; import bench_core; "
            f"open({str(out)!r}, 'w').write(json.dumps(bench_core.measure({str(data)!r}, {repeat})))"
        )
        subprocess.run([sys.executable, "-c", code], check=True, cwd=root)
        return json.loads(out.read_text())


def main() -> None:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, help="a git revision to run side by side")
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    sys.path[:0] = [str(ROOT), str(HERE)]
    from _common import RESULTS, table, worktree

    runs: dict[str, list[dict[str, Any]]] = {"after": [], "before": []}
    with worktree(args.before) as tree, tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "cases.npz"
        np.savez(
            data,
            **{f"{n}_{k}": v for n, (r, o) in cases().items() for k, v in (("route", r), ("obstacles", o))},
        )
        for _ in range(2):
            runs["after"].append(_run(ROOT, data, args.repeat))
            if tree is not None:
                runs["before"].append(_run(tree, data, args.repeat))
    rows = []
    for case in runs["after"][0]:
        row: dict[str, Any] = {
            "case": case,
            **{k: runs["after"][0][case][k] for k in ("obstacles", "route_vertices")},
        }
        for side in ("after", "before"):
            if not runs[side]:
                continue
            ms = [t for r in runs[side] for t in r[case]["ms"]]
            row[f"{side} min ms"] = round(min(ms), 3)
            row[f"{side} median ms"] = round(float(np.median(ms)), 3)
            row[f"{side} sweeps"] = runs[side][0][case]["sweeps"]
            row[f"{side} length"] = runs[side][0][case]["length"]
        if runs["before"]:
            row["before/after (median)"] = round(row["before median ms"] / row["after median ms"], 2)
            row["length rel diff"] = abs(row["after length"] - row["before length"]) / row["before length"]
        rows.append(row)
    cols = [c for c in rows[0] if not c.endswith(" length")]
    print(table(rows, cols))
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "core.json"
    path.write_text(json.dumps({"before": args.before, "repeat": args.repeat, "rows": rows}, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
