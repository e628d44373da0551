"""The hostile review's attacks against a real server: status, time, peak RSS, /healthz.

Starts ``python -m service`` on loopback (from this checkout, or with
``--repo DIR`` from another one, an older commit say, to compare), runs each
attack of ``tests/service/_attacks.py`` in turn and prints a table.  An
attacker waits at most ``--client-timeout`` seconds for an answer.

``--round 3`` runs the third review's attacks instead (the layer stores,
streams and batches, ``tests/service/_attacks3.py``), on the GeoPackage
store or, with ``--postgis``, on a throwaway PostGIS cluster.  ``--round 4``
runs the fourth's (``tests/service/_attacks4.py``: connection floods, a
plan's deadline, jobs' owners and bounds, paging cursors, work left behind
by its client, routes in pieces, killed workers, a second server on the
port), one line per finding with the figure the review measured.

Run ``python bench/attack.py [--repo DIR] [--name before] [--round 3|4]``; writes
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
from tests.service import _attacks3 as A3  # noqa: E402
from tests.service import _attacks4 as A4  # noqa: E402
from tests.service._server import start  # noqa: E402


def _round3(postgis_url: str | None) -> list[tuple[dict[str, str], object]]:
    """The third review's attacks: (extra environment, attack) each."""
    import tempfile

    def store() -> dict[str, str]:
        env = {"STON_ADMIN_TOKEN": A3.TOKEN, "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-attack-")}
        if postgis_url:
            env["STON_DATABASE_URL"] = postgis_url
        return env

    def layered(setup, attack):
        def run(s):
            for name in ("race", "dense", "points", "star", "huge", "flip"):
                A3.httpx.delete(f"{s.base}/v1/layers/{name}", headers=A3.AUTH, timeout=60)
            if setup is not None:
                setup(s.base)
            return attack(s.base, s.proc.pid)

        return run

    return [
        ({"STON_ADMIN_TOKEN": ""}, lambda s: A3.empty_token_write(s.base, s.proc.pid)),
        (store(), layered(None, A3.concurrent_puts)),
        ({}, lambda s: A3.slow_stream_readers(s.base, s.proc.pid)),
        (store(), layered(A3.store_dense, A3.wide_fetch)),
        (store(), layered(None, A3.import_points)),
        (store(), layered(None, A3.star_import)),
        (store(), layered(A3.store_huge, A3.huge_feature_reads)),
        ({"STON_MAX_SNAPSHOT_VERTICES": "200000"}, lambda s: A3.stream_flood(s.base, s.proc.pid)),
        ({"STON_MAX_SNAPSHOT_VERTICES": "300000"}, lambda s: A3.batch_snapshots(s.base, s.proc.pid)),
        (
            {"STON_MAX_IN_FLIGHT": "2", "STON_MAX_QUEUE_WAIT_MS": "5000"},
            lambda s: A3.batches_and_singles(s.base, s.proc.pid),
        ),
        ({}, lambda s: A3.inline_stars(s.base, s.proc.pid)),
        (store(), layered(None, A3.features_while_replaced)),
    ]


def _round4() -> list[tuple[dict[str, str], object]]:
    """The fourth review's attacks: (extra environment, attack) each, each with a store of its
    own, so that one attack's jobs never count against the next."""
    import tempfile

    def own(**env: str) -> dict[str, str]:
        return {"STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-attack4-"), **env}

    return [
        (own(STON_HEADER_TIMEOUT_S="60"), lambda s: A4.idle_flood(s.base, s.port, s.proc.pid)),
        (own(), lambda s: A4.plan_deadline(s.base, s.proc.pid)),
        (own(), lambda s: A4.invented_tokens(s.base, s.proc.pid)),
        (own(), lambda s: A4.forwarded_for(s.base, s.proc.pid)),
        (own(STON_MAX_JOB_BYTES_PER_CLIENT="2000000"), lambda s: A4.kept_results(s.base, s.proc.pid)),
        (own(STON_ADMIN_TOKEN=A4.TOKEN), lambda s: A4.large_cursor(s.base, s.proc.pid)),
        (own(STON_MAX_IN_FLIGHT="1"), lambda s: A4.detour_left_behind(s.base, s.proc.pid)),
        (
            own(STON_MAX_IN_FLIGHT="1", STON_DEFAULT_BATCH_DEADLINE_MS="300000"),
            lambda s: A4.sync_batch_left_behind(s.base, s.proc.pid),
        ),
        (own(), lambda s: A4.pieces_deadline(s.base, s.proc.pid)),
        (own(STON_WORKERS="2"), lambda s: A4.killed_jobs(s.base, s.proc.pid)),
        (own(), lambda s: A4.band_round_the_world(s.base, s.proc.pid)),
        (own(), lambda s: A4.far_ends_pointer(s.base, s.proc.pid)),
        (
            own(STON_WORKERS="2", STON_ADMIN_TOKEN=A4.TOKEN),
            lambda s: A4.second_server(s.base, s.port, s.proc.pid),
        ),
        (own(STON_WORKERS="2"), lambda s: A4.killed_worker_queue(s.base, s.proc.pid)),
    ]


def _more_files() -> None:
    """As many open files as allowed: a flood holds a thousand sockets."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = 65536 if hard == resource.RLIM_INFINITY else hard
    if soft < want:
        resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repo", type=Path, default=ROOT, help="serve the service from this checkout")
    ap.add_argument("--name", default="after", help="label for the results file")
    ap.add_argument("--client-timeout", type=float, default=60.0)
    ap.add_argument("--round", type=int, choices=(2, 3, 4), default=2, help="which review's attacks")
    ap.add_argument("--postgis", action="store_true", help="round 3 on a throwaway PostGIS cluster")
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
    runs: list[tuple[dict[str, str], object]] = [({}, a) for a in attacks]
    cluster = None
    if args.round == 3:
        if args.postgis:
            from tests.layers._postgres import Cluster

            cluster = Cluster()
        runs = _round3(cluster.url if cluster else None)
    if args.round == 4:
        _more_files()
        runs = _round4()
    rows = []
    for extra, attack in runs:
        srv = start({**env, **extra})  # a fresh server each, so one attack's leftovers never slow the next
        try:
            o = attack(srv)  # type: ignore[operator]
        except Exception as e:  # an attack the older code cannot even take part in
            o = A.Outcome(
                getattr(attack, "__name__", "attack"), f"error: {type(e).__name__}", 0.0, note=str(e)[:60]
            )
        finally:
            srv.stop()
        row = asdict(o)
        row["note"] = row["note"][:60]
        rows.append(row)
        print(f"done: {o.name}", flush=True)
    cols = ["name", "status", "seconds", "rss_growth_mb", "healthz_max_s", "note"]
    print(table(rows, cols))
    if cluster is not None:
        cluster.destroy()
    print(f"wrote {write('attack-' + args.name, rows, repo=str(args.repo), round=args.round)}")


if __name__ == "__main__":
    main()
