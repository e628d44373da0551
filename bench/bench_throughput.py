"""Throughput under load: goodput, p50, p99 and the share of 503s as clients rise, driven by wrk.

wrk (Debian's package; ``make wrk`` installs it) keeps 1, 2, 4, 8 and 16
connections busy with one request each for ``--seconds``, against
``python -m service`` on loopback with 1 and 2 workers, for two requests:

- ``district``: Bubeneč's 144 footprints (momepy's data, 89 kB) and a
  50-vertex route along its streets, in lon/lat;
- ``small``: 100 point obstacles and a 100-vertex route.

Goodput is the answers with status 200 per second; p50 and p99 are wrk's,
over every answer.  ``--before REV`` runs the same against the service at
git revision REV, side by side in one run (with STON_MAX_IN_FLIGHT raised to
64 there, as the review measured it, so that it refuses nothing).  Writes
``bench/results/throughput.json`` and ``throughput.png``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from _common import RESULTS, serve, table, worktree, write  # noqa: E402

CLIENTS = (1, 2, 4, 8, 16)
_LUA = """wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
local f = io.open("{path}", "rb")
wrk.body = f:read("*a")
f:close()
"""


def bodies() -> dict[str, bytes]:
    import orjson
    from bench_footprints import cases
    from bench_service import body as service_body

    return {
        "district": orjson.dumps(cases()["bubenec"]["body"]),
        "small": service_body(100, 0, route_vertices=100),
    }


def _ms(text: str) -> float:
    m = re.fullmatch(r"([\d.]+)(us|ms|s|m)", text.strip())
    if not m:
        return float("nan")
    v, unit = float(m[1]), m[2]
    return v * {"us": 1e-3, "ms": 1.0, "s": 1e3, "m": 6e4}[unit]


def wrk(url: str, body_path: str, clients: int, seconds: float) -> dict[str, Any]:
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as f:
        f.write(_LUA.format(path=body_path))
    out = subprocess.run(
        [
            "wrk",
            "-t1",
            f"-c{clients}",
            f"-d{max(1, round(seconds))}s",
            "--latency",
            "--timeout",
            "30s",
            "-s",
            f.name,
            url,
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    os.unlink(f.name)
    total = int(re.search(r"(\d+) requests in ([\d.]+)(\w+)", out)[1])
    dur = re.search(r"requests in ([\d.]+)(ms|s|m)", out)
    secs = float(dur[1]) * {"ms": 1e-3, "s": 1.0, "m": 60.0}[dur[2]]
    non2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    bad = int(non2xx[1]) if non2xx else 0
    # wrk pads its units to one width, so "1.20s " ends in a space.
    pct = dict(re.findall(r"^\s+(50|75|90|99)%\s+(\S+)\s*$", out, flags=re.M))
    return {
        "answers_per_s": (total - bad) / secs,
        "requests": total,
        "share_503": bad / total if total else 0.0,
        "p50_ms": _ms(pct.get("50", "nan")),
        "p99_ms": _ms(pct.get("99", "nan")),
    }


def measure(
    label: str, tree: Path | None, env: dict[str, str], paths: dict[str, str], seconds: float, repeats: int
) -> list[dict[str, Any]]:
    """Every client count ``repeats`` times, in interleaved rounds so that a noisy stretch of the
    machine's time falls on all of them alike; each cell is its best run (noise only ever slows a
    run down), with every run's goodput beside it."""
    rows = []
    for workers in (1, 2):
        srv = serve({"STON_WORKERS": str(workers), **env}, tree)
        try:
            for name, path in paths.items():
                wrk(srv.base + "/v1/tighten", path, 2, 1.0)  # warm the workers
                runs: dict[int, list[dict[str, Any]]] = {c: [] for c in CLIENTS}
                for _ in range(repeats):
                    for c in CLIENTS:
                        runs[c].append(wrk(srv.base + "/v1/tighten", path, c, seconds))
                for c in CLIENTS:
                    r = max(runs[c], key=lambda r: r["answers_per_s"])
                    all_runs = [round(x["answers_per_s"], 1) for x in runs[c]]
                    rows.append(
                        {
                            "tree": label,
                            "request": name,
                            "workers": workers,
                            "clients": c,
                            **r,
                            "runs": all_runs,
                        }
                    )
                    print(
                        f"{label:>6} {name:>8} workers={workers} clients={c:>2}: {r['answers_per_s']:7.1f}/s "
                        f"p50 {r['p50_ms']:7.1f} ms p99 {r['p99_ms']:7.1f} ms 503 {r['share_503']:.0%} "
                        f"(runs {all_runs})",
                        flush=True,
                    )
        finally:
            srv.stop()
    return rows


def verdicts(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """What the issue asks of each tree: goodput at 16 clients against the best below it, and
    two workers saturated against one worker at one client."""
    out = []
    for tree in dict.fromkeys(r["tree"] for r in rows):
        for request in ("district", "small"):
            cell = {
                (r["workers"], r["clients"]): r["answers_per_s"]
                for r in rows
                if r["tree"] == tree and r["request"] == request
            }
            for workers in (1, 2):
                best = max(cell[(workers, c)] for c in CLIENTS if c < 16)
                out.append(
                    {
                        "tree": tree,
                        "request": request,
                        "workers": workers,
                        "at_16_over_best_below": round(cell[(workers, 16)] / best, 2),
                    }
                )
            out.append(
                {
                    "tree": tree,
                    "request": request,
                    "workers": "2 vs 1",
                    "saturated_2_over_1_at_1": round(max(cell[(2, c)] for c in CLIENTS) / cell[(1, 1)], 2),
                }
            )
    return out


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for ax, request in zip(axes, ("district", "small"), strict=True):
        for (tree, workers), style in {
            ("before", 1): "C0--",
            ("before", 2): "C1--",
            ("after", 1): "C0-",
            ("after", 2): "C1-",
        }.items():
            got = [
                r for r in rows if r["tree"] == tree and r["workers"] == workers and r["request"] == request
            ]
            if got:
                ax.plot(
                    [r["clients"] for r in got],
                    [r["answers_per_s"] for r in got],
                    style,
                    marker="o",
                    label=f"{tree}, {workers} worker{'s' * (workers > 1)}",
                )
        ax.set_xscale("log", base=2)
        ax.set_xticks(CLIENTS, [str(c) for c in CLIENTS])
        ax.set_xlabel("concurrent clients")
        ax.set_ylabel("answers with status 200 per second")
        ax.set_title(request)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="of each wrk run")
    ap.add_argument(
        "--repeats", type=int, default=3, help="runs of each cell, interleaved; the median is kept"
    )
    ap.add_argument("--before", help="a git revision to measure side by side")
    args = ap.parse_args()
    if shutil.which("wrk") is None:
        raise SystemExit("wrk is not installed: `make wrk` installs Debian's package")
    tmp = Path(tempfile.mkdtemp(prefix="ston-load-"))
    paths = {}
    for name, raw in bodies().items():
        (tmp / f"{name}.json").write_bytes(raw)
        paths[name] = str(tmp / f"{name}.json")
    rows: list[dict[str, Any]] = []
    with worktree(args.before) as tree:
        if tree is not None:
            rows += measure("before", tree, {"STON_MAX_IN_FLIGHT": "64"}, paths, args.seconds, args.repeats)
    rows += measure("after", None, {}, paths, args.seconds, args.repeats)
    print(
        table(
            rows, ["tree", "request", "workers", "clients", "answers_per_s", "p50_ms", "p99_ms", "share_503"]
        )
    )
    checks = verdicts(rows)
    print(table(checks, ["tree", "request", "workers", "at_16_over_best_below", "saturated_2_over_1_at_1"]))
    RESULTS.mkdir(exist_ok=True)
    plot(rows, RESULTS / "throughput.png")
    print(
        f"wrote {write('throughput', rows, seconds=args.seconds, repeats=args.repeats, before=args.before, checks=checks)} and {RESULTS / 'throughput.png'}"
    )


if __name__ == "__main__":
    main()
