"""The hostile review's attacks against a real server: status, time, peak RSS, /healthz.

Starts ``python -m service`` on loopback (from this checkout, or with
``--repo DIR`` from another one, an older commit say, to compare), runs each
attack of ``tests/service/_attacks.py`` in turn and prints a table.  An
attacker waits at most ``--client-timeout`` seconds for an answer.

Run ``python bench/attack.py [--repo DIR] [--name before]``; writes
``bench/results/attack-NAME.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import asdict
from pathlib import Path

from _common import table, write

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.service import _attacks as A  # noqa: E402
from tests.service._server import start  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repo", type=Path, default=ROOT, help="serve the service from this checkout")
    ap.add_argument("--name", default="after", help="label for the results file")
    ap.add_argument("--client-timeout", type=float, default=60.0)
    args = ap.parse_args()
    A.CLIENT_TIMEOUT_S = args.client_timeout
    os.environ["PYTHONPATH"] = str(args.repo.resolve())
    os.chdir(args.repo)  # python -m service resolves the package from here first
    env = {"STON_HEADER_TIMEOUT_S": "1", "STON_BODY_TIMEOUT_S": "2", "STON_WRITE_TIMEOUT_S": "2"}
    attacks = [
        lambda s: A.star_polygon(s.base, s.proc.pid),
        lambda s: A.crs_bomb(s.base, s.proc.pid),
        lambda s: A.unknown_crs_echo(s.base, s.proc.pid),
        lambda s: A.near_collinear_hull(s.base, s.proc.pid),
        lambda s: A.circle_hull(s.base, s.proc.pid),
        lambda s: A.route_over_an_arc(s.base, s.proc.pid),
        lambda s: A.verify_big(s.base, s.proc.pid),
        lambda s: A.clearance_amplified(s.base, s.proc.pid),
        lambda s: A.snapshot_flood(s.base, s.proc.pid),
        lambda s: A.slow_bodies(s.base, s.port, s.proc.pid),
        lambda s: A.idle_connections(s.base, s.port, s.proc.pid),
        lambda s: A.hangup_mid_solve(s.base, s.port, s.proc.pid),
        lambda s: A.antimeridian_zigzag(s.base, s.proc.pid),
        lambda s: A.lone_surrogate(s.base, s.proc.pid),
        lambda s: A.unread_response(s.base, s.port, s.proc.pid),
    ]
    rows = []
    for attack in attacks:
        srv = start(env)  # a fresh server each, so one attack's leftovers never slow the next
        try:
            o = attack(srv)
        finally:
            srv.stop()
        row = asdict(o)
        row["note"] = row["note"][:60]
        rows.append(row)
        print(f"done: {o.name}", flush=True)
    cols = ["name", "status", "seconds", "rss_growth_mb", "healthz_max_s", "note"]
    print(table(rows, cols))
    print(f"wrote {write('attack-' + args.name, rows, repo=str(args.repo))}")


if __name__ == "__main__":
    main()
