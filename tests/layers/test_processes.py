"""OGC API – Processes against a real uvicorn on both stores, called by OWSLib and by hand.

The checks follow the abstract test suite of OGC 18-062r2 (Processes Part 1);
each names its test.  Jobs are kept in the layer store, so a second server
on the same store answers for them, and a server killed mid-job leaves a job
that says it failed.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import httpx
import pytest

from service.web.processes import CONFORMANCE as PROCESSES_CONFORMANCE
from service.web.schemas import HullRequest, SmoothRequest, TightenBatch, TightenRequest

from ..service._server import start

EX = Path(__file__).resolve().parents[2] / "examples"
ROUTE = json.loads((EX / "buildings" / "route.geojson").read_text())
OBSTACLES = json.loads((EX / "buildings" / "obstacles.geojson").read_text())
WINDING = {
    "route": json.loads((EX / "winding" / "route.geojson").read_text()),
    "obstacles": json.loads((EX / "winding" / "obstacles.geojson").read_text()),
}
EXC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"


def _env(kind: str, request, data: str | None = None, **more: str) -> dict[str, str]:
    env = {"STON_DATA_DIR": data or tempfile.mkdtemp(prefix="ston-proc-"), "STON_JOB_STALE_S": "3", **more}
    if kind == "postgis":
        env["STON_DATABASE_URL"] = request.getfixturevalue("postgres").url
    return env


@pytest.fixture(scope="module", params=["geopackage", "postgis"])
def server(request):
    env = _env(request.param, request)
    srv = start(env)
    srv.env, srv.kind = env, request.param
    srv.ogc = srv.base + "/ogc"
    yield srv
    srv.stop()


def _wait(url: str, until=("successful", "failed"), timeout: float = 300, **headers: str) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        doc = httpx.get(url, headers=headers, timeout=30).json()
        if doc["status"] in until:
            return doc
        time.sleep(0.1)
    raise AssertionError(f"job at {url} still {doc['status']} after {timeout} s")


def _async(base: str, process: str, inputs: dict, **headers: str) -> httpx.Response:
    return httpx.post(
        f"{base}/processes/{process}/execution",
        json={"inputs": inputs},
        headers={"Prefer": "respond-async", **headers},
        timeout=30,
    )


# -- the abstract test suite --


def test_landing_page_and_conformance_declare_processes(server):
    # /conf/core/landing-page-success: links to the processes and the job list.
    rels = {ln["rel"] for ln in httpx.get(server.ogc).json()["links"]}
    assert {
        "http://www.opengis.net/def/rel/ogc/1.0/processes",
        "http://www.opengis.net/def/rel/ogc/1.0/job-list",
    } <= rels
    # /conf/core/conformance-success
    assert set(PROCESSES_CONFORMANCE) <= set(httpx.get(server.ogc + "/conformance").json()["conformsTo"])


def test_process_list_and_descriptions_come_from_the_v1_models(server):
    # /conf/core/process-list-success, /conf/ogc-process-description/json-encoding
    listed = httpx.get(server.ogc + "/processes").json()["processes"]
    assert [p["id"] for p in listed] == ["tighten", "smooth", "hull", "tighten-batch", "smooth-batch"]
    models = {
        "tighten": TightenRequest,
        "smooth": SmoothRequest,
        "hull": HullRequest,
        "tighten-batch": TightenBatch,
    }
    for p in listed:
        assert {"id", "version", "jobControlOptions", "links"} <= set(p)
        assert {"sync-execute", "async-execute"} <= set(p["jobControlOptions"])
        rels = {ln["rel"] for ln in p["links"]}
        assert {"self", "http://www.opengis.net/def/rel/ogc/1.0/execute"} <= rels
        # /conf/core/process-success: the description's inputs are the /v1 body's members.
        d = httpx.get(f"{server.ogc}/processes/{p['id']}").json()
        if p["id"] in models:
            assert set(d["inputs"]) == set(models[p["id"]].model_fields)
        assert all("schema" in i and i["maxOccurs"] == 1 for i in d["inputs"].values())
        assert d["outputs"]["result"]["schema"]["contentMediaType"] == "application/geo+json"
    opts = httpx.get(server.ogc + "/processes/smooth").json()["inputs"]["options"]["schema"]
    assert "clearance_m" in json.dumps(opts) and "$ref" not in json.dumps(opts)
    # /conf/core/process-exception/no-such-process
    r = httpx.get(server.ogc + "/processes/nope")
    assert r.status_code == 404 and r.json()["type"] == EXC + "no-such-process"


def test_sync_execution_answers_as_v1(server):
    # /conf/core/process-execute-sync-one (raw) and ... -sync-document
    for process, body in (
        ("tighten", {"route": ROUTE, "obstacles": OBSTACLES}),
        ("smooth", {"route": ROUTE, "obstacles": OBSTACLES, "options": {"clearance_m": 1}}),
        ("hull", {"points": OBSTACLES}),
    ):
        v1 = httpx.post(f"{server.base}/v1/{process}", json=body, timeout=30).json()
        raw = httpx.post(f"{server.ogc}/processes/{process}/execution", json={"inputs": body}, timeout=30)
        assert raw.status_code == 200 and raw.headers["content-type"] == "application/geo+json"
        assert raw.json()["geometry"] == v1["geometry"]
        doc = httpx.post(
            f"{server.ogc}/processes/{process}/execution",
            json={"inputs": body, "response": "document"},
            timeout=30,
        ).json()
        assert doc["result"]["geometry"] == v1["geometry"]
    # Bad inputs: 422, with pointers into the execute request's own body.
    bad = httpx.post(
        f"{server.ogc}/processes/tighten/execution",
        json={"inputs": {"route": {"type": "LineString", "coordinates": [[0, 0]]}, "obstacles": OBSTACLES}},
    )
    assert bad.status_code == 422 and bad.json()["errors"][0]["pointer"] == "/inputs/route/coordinates"
    assert httpx.post(f"{server.ogc}/processes/tighten/execution", json={"route": ROUTE}).status_code == 422


def test_async_jobs_poll_results_list_and_dismiss(server):
    # /conf/core/process-execute-async-*, /conf/core/job-success, /conf/core/job-results-success
    r = _async(server.ogc, "tighten", {"route": ROUTE, "obstacles": OBSTACLES})
    assert r.status_code == 201
    info = r.json()
    assert r.headers["location"] == f"{server.ogc}/jobs/{info['jobID']}" and info["status"] == "accepted"
    done = _wait(r.headers["location"])
    assert done["status"] == "successful" and done["progress"] == 100 and done["finished"] >= done["started"]
    results = [ln["href"] for ln in done["links"] if ln["rel"].endswith("/results")]
    got = httpx.get(results[0]).json()
    v1 = httpx.post(f"{server.base}/v1/tighten", json={"route": ROUTE, "obstacles": OBSTACLES}).json()
    assert got["geometry"] == v1["geometry"]
    # /conf/job-list/job-list-success: this client's jobs.
    assert info["jobID"] in [j["jobID"] for j in httpx.get(server.ogc + "/jobs").json()["jobs"]]
    # A batch job reports its progress in routes.
    batch = {"routes": {"type": "FeatureCollection", "features": [ROUTE] * 6}, "obstacles": OBSTACLES}
    b = _wait(_async(server.ogc, "tighten-batch", batch).headers["location"])
    assert b["status"] == "successful"
    answer = httpx.get(f"{server.ogc}/jobs/{b['jobID']}/results").json()
    assert len(answer["features"]) == 6 and answer["summary"]["solved"] == 6
    # A failed job says why, as a problem document, at its results.
    f = _wait(
        _async(
            server.ogc,
            "tighten",
            {"route": {"type": "LineString", "coordinates": [[0, 0]]}, "obstacles": OBSTACLES},
        ).headers["location"]
    )
    assert f["status"] == "failed" and "at least 2 route points" in f["message"]
    failed = httpx.get(f"{server.ogc}/jobs/{f['jobID']}/results")
    assert failed.status_code == 422 and failed.json()["errors"][0]["pointer"] == "/inputs/route/coordinates"
    # /conf/dismiss/job-dismiss-success: a running job stops, and is gone.
    slow = {**WINDING, "options": {"schedule": "paper", "deadline_ms": 30000}}
    job = _async(server.ogc, "tighten", slow).json()
    url = f"{server.ogc}/jobs/{job['jobID']}"
    _wait(url, until=("running",))
    gone = httpx.delete(url)
    assert gone.status_code == 200 and gone.json()["status"] == "dismissed"
    assert httpx.get(url).json()["type"] == EXC + "no-such-job"
    # /conf/core/job-results-exception/results-not-ready
    job = _async(server.ogc, "tighten", slow).json()
    early = httpx.get(f"{server.ogc}/jobs/{job['jobID']}/results")
    assert early.status_code == 404 and early.json()["type"] == EXC + "result-not-ready"
    httpx.delete(f"{server.ogc}/jobs/{job['jobID']}")


def test_owslib_processes_client(server):
    from owslib.ogcapi.processes import Processes

    api = Processes(server.ogc)
    assert [p["id"] for p in api.processes()][:3] == ["tighten", "smooth", "hull"]
    assert "route" in api.process("tighten")["inputs"]
    inputs = {"route": ROUTE, "obstacles": OBSTACLES}
    sync = api.execute("tighten", inputs=inputs)  # OWSLib asks for a results document
    v1 = httpx.post(f"{server.base}/v1/tighten", json=inputs).json()
    assert sync["result"]["geometry"] == v1["geometry"]
    job = api.execute("tighten", inputs=inputs, async_=True)
    assert job["status"] in ("accepted", "running", "successful")
    # OWSLib has no job calls of its own: its request helper reads the job and its results.
    for _ in range(200):
        status = api._request(path=f"jobs/{job['jobID']}")
        if status["status"] == "successful":
            break
        time.sleep(0.05)
    assert status["status"] == "successful"
    assert api._request(path=f"jobs/{job['jobID']}/results")["result"]["geometry"] == v1["geometry"]


def test_a_replica_answers_for_a_job_and_a_killed_worker_says_its_job_failed(server, request):
    """Another server on the same store reads the job; a server killed mid-job leaves a job that
    says, once its heartbeat is stale, that its worker stopped."""
    other = start(server.env)
    try:
        job = _async(server.ogc, "tighten", {"route": ROUTE, "obstacles": OBSTACLES}).json()
        done = _wait(f"{other.base}/ogc/jobs/{job['jobID']}")
        assert done["status"] == "successful"
        slow = {**WINDING, "options": {"schedule": "paper", "deadline_ms": 60000, "max_sweeps": 100000}}
        doomed = _async(other.base + "/ogc", "tighten", slow).json()
        _wait(f"{other.base}/ogc/jobs/{doomed['jobID']}", until=("running",))
        other.proc.kill()  # no goodbye: the job is left running, untouched
        other.proc.wait(10)
        lost = _wait(f"{server.ogc}/jobs/{doomed['jobID']}", timeout=30)
        assert lost["status"] == "failed" and "the worker running this job stopped" in lost["message"]
        assert httpx.get(f"{server.ogc}/jobs/{doomed['jobID']}/results").status_code == 503
    finally:
        other.stop()


def test_a_client_has_a_cap_on_jobs_at_once(request):
    """The cap is per client: the operator (the checked admin token) or an address.  Tokens made
    up per job are keys to the jobs, not new clients, so they do not get round it (issue 42, M3)."""
    srv = start(
        {
            "STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-cap-"),
            "STON_MAX_JOBS_PER_CLIENT": "1",
            "STON_ADMIN_TOKEN": "the-operator",
        }
    )
    try:
        slow = {**WINDING, "options": {"schedule": "paper", "deadline_ms": 30000}}
        first = _async(srv.base + "/ogc", "tighten", slow)
        assert first.status_code == 201
        second = _async(srv.base + "/ogc", "tighten", slow)
        assert second.status_code == 429 and second.headers["retry-after"] == "5"
        for k in range(5):
            made_up = _async(srv.base + "/ogc", "tighten", slow, Authorization=f"Bearer invented-{k}")
            assert made_up.status_code == 429, made_up.text
        # The operator is another client, counted apart.
        assert (
            _async(srv.base + "/ogc", "tighten", slow, Authorization="Bearer the-operator").status_code == 201
        )
        httpx.delete(f"{srv.base}/ogc/jobs/{first.json()['jobID']}")
        assert _async(srv.base + "/ogc", "hull", {"points": OBSTACLES}).status_code == 201
    finally:
        srv.stop()


def test_html_for_browsers_json_for_clients(server):
    browser = {"Accept": "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"}
    for path in ("", "/conformance", "/collections", "/processes", "/processes/tighten", "/jobs"):
        page = httpx.get(server.ogc + path, headers=browser)
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html"), path
        assert "<h1>" in page.text and "<script" not in page.text
        assert httpx.get(server.ogc + path).headers["content-type"].startswith("application/json")
        assert (
            httpx.get(server.ogc + path, params={"f": "html"}).headers["content-type"].startswith("text/html")
        )
    # The map page is still the map page.
    assert "leaflet" in httpx.get(server.base + "/", headers=browser).text.lower()


def test_the_job_store_forgets_finished_jobs_after_retention(tmp_path):
    from service.web.jobs import Job, SqliteJobs

    jobs = SqliteJobs(tmp_path)
    old, running = Job.new("tighten", "a"), Job.new("tighten", "a")
    old.status, old.finished = "successful", time.time() - 100_000
    jobs.create(old)
    jobs.create(running)
    jobs.finish(old, b"{}")
    assert jobs.purge(time.time() - 86_400) == 1
    assert jobs.get(old.id) is None and jobs.get(running.id) is not None
    assert jobs.active("a") == 1 and jobs.active("b") == 0


def test_a_worker_holds_a_bounded_number_of_jobs(tmp_path):
    """Jobs waiting for a worker's pool count against STON_MAX_QUEUE, as waiting requests do."""
    from fastapi.testclient import TestClient

    from service.settings import Settings
    from service.web.app import create_app

    app = create_app(Settings(data_dir=str(tmp_path), max_queue=1, max_jobs_per_client=10))
    slow = {**WINDING, "options": {"schedule": "paper", "deadline_ms": 30000}}
    with TestClient(app) as c:
        first = c.post(
            "/ogc/processes/tighten/execution", json={"inputs": slow}, headers={"Prefer": "respond-async"}
        )
        assert first.status_code == 201
        second = c.post(
            "/ogc/processes/tighten/execution", json={"inputs": slow}, headers={"Prefer": "respond-async"}
        )
        assert second.status_code == 503 and second.headers["retry-after"] == "5"
        assert c.delete(first.headers["location"].removeprefix("http://testserver")).status_code == 200


def test_a_synchronous_batch_stops_when_its_client_hangs_up_and_gives_its_slot_back():
    """A synchronous tighten-batch execution runs as /v1/tighten/batch does: a slot per route,
    and the client's hang-up stops it between sweeps.  Before, it held the worker's only slot
    for the whole batch, whoever was waiting."""
    # The batch may run 300 s; a request waits up to 100 s for the slot, ample once the batch stops.
    env = {
        "STON_MAX_IN_FLIGHT": "1",
        "STON_MAX_QUEUE_WAIT_MS": "100000",
        "STON_DEFAULT_BATCH_DEADLINE_MS": "300000",
    }
    srv = start({**env, "STON_DATA_DIR": tempfile.mkdtemp()})
    try:
        feature = WINDING["route"]  # a Feature
        endless = {"schedule": "paper", "epsilon": 1e-12, "max_sweeps": 10**6}
        slow = {
            "inputs": {
                "routes": {"type": "FeatureCollection", "features": [feature] * 40},  # minutes of work
                "obstacles": WINDING["obstacles"],
                "options": endless,
            }
        }
        with pytest.raises(httpx.ReadTimeout):  # the client gives up and hangs up
            httpx.post(f"{srv.base}/ogc/processes/tighten-batch/execution", json=slow, timeout=3)
        # The slot comes back once the batch has stopped: a small request waiting for it is served.
        small = {**WINDING, "options": {"max_sweeps": 5}}
        r = httpx.post(f"{srv.base}/v1/tighten", json=small, timeout=200)
        assert r.status_code == 200, r.text[:300]
    finally:
        log = srv.stop()
    assert "Traceback" not in log


def test_a_job_is_its_owners_alone(server):
    """A job is read, its result fetched and it is dismissed only by whoever asked for it: the
    same bearer token, or without one the same address.  To anyone else, and to the owner's
    address under another token, it does not exist (issue 42, M3)."""
    alice, mallory = {"Authorization": "Bearer alice"}, {"Authorization": "Bearer mallory"}
    r = _async(server.ogc, "tighten", {"route": ROUTE, "obstacles": OBSTACLES}, **alice)
    assert r.status_code == 201, r.text
    url = r.headers["location"]
    assert _wait(url, **alice)["status"] == "successful"
    for who in (mallory, {}):
        for method, path in (("GET", url), ("GET", url + "/results"), ("DELETE", url)):
            got = httpx.request(method, path, headers=who, timeout=30)
            assert got.status_code == 404 and got.json()["type"] == EXC + "no-such-job", (who, method, path)
        assert r.json()["jobID"] not in [
            j["jobID"] for j in httpx.get(server.ogc + "/jobs", headers=who).json()["jobs"]
        ]
    # Still there for its owner, and theirs to dismiss.
    assert httpx.get(url + "/results", headers=alice).status_code == 200
    assert httpx.delete(url, headers=alice).json()["status"] == "dismissed"


def test_jobs_a_killed_worker_left_do_not_hold_the_cap(request):
    """A client at its cap whose jobs died with their worker (kill -9) is not refused for them:
    once their heartbeat is stale, the next submission settles them and is accepted (issue 42,
    L1).  Before, they counted until the client listed its jobs."""
    env = _env("geopackage", request, STON_MAX_JOBS_PER_CLIENT="1")
    doomed = start(env)
    try:
        slow = {**WINDING, "options": {"schedule": "paper", "epsilon": 1e-12, "max_sweeps": 10**6}}
        job = _async(doomed.base + "/ogc", "tighten", slow).json()
        _wait(f"{doomed.base}/ogc/jobs/{job['jobID']}", until=("running",))
        doomed.proc.kill()  # no goodbye: the job is left running, untouched
        doomed.proc.wait(10)
    finally:
        doomed.stop()
    srv = start(env)
    try:
        _accepted_once_lost(srv.base, job["jobID"])  # the heartbeat is stale 3 s after the kill
    finally:
        srv.stop()


def _accepted_once_lost(base: str, job_id: str, within_s: float = 120.0) -> None:
    """The client at its cap asks for another job until it is not refused for the cap (within an
    ample ``within_s``), and the job it lost says so."""
    deadline, r = time.monotonic() + within_s, None
    while time.monotonic() < deadline:
        try:
            r = _async(base + "/ogc", "hull", {"points": OBSTACLES})
            if r.status_code != 429:
                break
        except httpx.HTTPError:  # the workers are being started
            pass
        time.sleep(0.5)
    assert r is not None and r.status_code == 201, None if r is None else r.text[:300]
    lost = httpx.get(f"{base}/ogc/jobs/{job_id}", timeout=30).json()
    assert lost["status"] == "failed" and "submit it again" in lost["message"]


def test_a_worker_started_in_place_of_a_killed_one_settles_the_jobs_it_left(tmp_path):
    """Two workers under the launcher, both killed with SIGKILL while a client's one job runs: the
    workers started in their place settle it as lost once it has missed its heartbeats, though
    STON_JOB_STALE_S (an hour here) is far off, so the client's next job is accepted (issue 42,
    L1: jobs of dead workers settled when the worker dies)."""
    import os
    import signal

    from tests.service._attacks4 import workers

    env = {
        "STON_DATA_DIR": str(tmp_path),
        "STON_WORKERS": "2",
        "STON_JOB_STALE_S": "3600",
        "STON_MAX_JOBS_PER_CLIENT": "1",
    }
    srv = start(env)
    try:
        slow = {**WINDING, "options": {"schedule": "paper", "epsilon": 1e-12, "max_sweeps": 10**6}}
        job = _async(srv.base + "/ogc", "tighten", slow).json()
        _wait(f"{srv.base}/ogc/jobs/{job['jobID']}", until=("running",))
        assert _async(srv.base + "/ogc", "hull", {"points": OBSTACLES}).status_code == 429
        for w in workers(srv.proc.pid):
            os.kill(w, signal.SIGKILL)
        _accepted_once_lost(srv.base, job["jobID"])  # settled some 7 s after a replacement is up
    finally:
        srv.stop()


def test_untouched_jobs_are_those_whose_heartbeat_stopped(store, tmp_path):
    from service.web.jobs import Job, open_jobs

    jobs = open_jobs(store, str(tmp_path))
    beating, stopped, done = (
        Job.new("tighten", "addr:a"),
        Job.new("tighten", "addr:b"),
        Job.new("hull", "addr:c"),
    )
    for j in (beating, stopped, done):
        jobs.create(j)
    stopped.updated = time.time() - 60
    jobs.save(stopped)
    done.status, done.finished, done.updated = "successful", time.time() - 60, time.time() - 60
    jobs.finish(done, b"{}")
    assert [j.id for j in jobs.untouched(time.time() - 30, 10)] == [stopped.id]
    jobs.touch([stopped.id])
    assert jobs.untouched(time.time() - 30, 10) == []


@pytest.mark.parametrize("trusted", ["", "127.0.0.1"])
def test_x_forwarded_for_names_the_client_only_from_a_trusted_proxy(trusted):
    """Without STON_TRUSTED_PROXIES a client is the address that connected, whatever its
    X-Forwarded-For says, so no one can pose as another address to list its jobs (issue 42, M3);
    behind a proxy the operator named, the forwarded address is the client."""
    srv = start({"STON_DATA_DIR": tempfile.mkdtemp(prefix="ston-xff-"), "STON_TRUSTED_PROXIES": trusted})
    try:
        posing = {"X-Forwarded-For": "203.0.113.7"}
        r = _async(srv.base + "/ogc", "hull", {"points": OBSTACLES}, **posing)
        assert r.status_code == 201, r.text
        job = r.json()["jobID"]

        def listed(**headers: str) -> bool:
            return job in [
                j["jobID"] for j in httpx.get(srv.base + "/ogc/jobs", headers=headers).json()["jobs"]
            ]

        if trusted:
            assert listed(**posing) and not listed()
        else:
            assert listed() and listed(**posing)
            # Another forwarded address sees the same jobs: the header is not believed at all.
            assert listed(**{"X-Forwarded-For": "198.51.100.1"})
    finally:
        srv.stop()


def test_a_result_is_read_in_pieces_and_what_a_client_keeps_is_counted(store, tmp_path):
    """Both job stores give a result back a piece at a time, byte for byte, and count a client's
    jobs and bytes kept under every key it sent (issue 42, M4)."""
    from service.web.jobs import Job, open_jobs

    jobs = open_jobs(store, str(tmp_path))
    body = bytes(range(256)) * (10 * 1024 + 3)  # 2.5 MiB and a little: pieces of 1 MiB and a remainder
    mine, keyed, theirs = (
        Job.new("tighten", "addr:1.2.3.4"),
        Job.new("hull", "addr:1.2.3.4 key:k"),
        Job.new("hull", "addr:1.2.3.40"),
    )
    for j, result in ((mine, body), (keyed, b"{}"), (theirs, b"[1]")):
        jobs.create(j)
        j.status, j.finished = "successful", time.time()
        jobs.finish(j, result)
    assert jobs.result_size(mine.id) == len(body)
    piece = 1 << 20
    assert b"".join(jobs.result_part(mine.id, s, piece) for s in range(0, len(body), piece)) == body
    assert jobs.kept("addr:1.2.3.4") == (2, len(body) + 2)  # not 1.2.3.40's, a longer address
    assert jobs.kept_bytes() >= len(body) + 5
    assert jobs.result_size("no-such-job") is None


def test_kept_jobs_and_their_bytes_are_bounded_per_client_and_in_all(tmp_path):
    srv = start(
        {
            "STON_DATA_DIR": str(tmp_path / "a"),
            "STON_MAX_JOBS_KEPT_PER_CLIENT": "2",
            "STON_MAX_JOB_RESULT_BYTES": "20000",  # a hull answer is 1.1 kB, 60 routes 70 kB
        }
    )
    try:
        hull = {"points": OBSTACLES}
        done = [_wait(_async(srv.base + "/ogc", "hull", hull).headers["location"]) for _ in range(2)]
        assert all(d["status"] == "successful" for d in done)
        third = _async(srv.base + "/ogc", "hull", hull)
        assert third.status_code == 429 and "jobs kept" in third.json()["detail"], third.text
        httpx.delete(f"{srv.base}/ogc/jobs/{done[0]['jobID']}")
        assert _async(srv.base + "/ogc", "hull", hull).status_code == 201
        # A result above STON_MAX_JOB_RESULT_BYTES fails its job, saying so, and is not kept.
        big = {"routes": {"type": "FeatureCollection", "features": [ROUTE] * 60}, "obstacles": OBSTACLES}
        httpx.delete(f"{srv.base}/ogc/jobs/{done[1]['jobID']}")
        f = _wait(_async(srv.base + "/ogc", "tighten-batch", big).headers["location"])
        assert f["status"] == "failed" and "STON_MAX_JOB_RESULT_BYTES" in f["message"], f
        r = httpx.get(f"{srv.base}/ogc/jobs/{f['jobID']}/results")
        assert r.status_code == 413 and r.json()["title"] == "Result too large"
    finally:
        srv.stop()
    # Bytes: one client past its own bound gets 429, and every client past the server's 507.
    for bound, status in (("STON_MAX_JOB_BYTES_PER_CLIENT", 429), ("STON_MAX_JOB_BYTES", 507)):
        srv = start({"STON_DATA_DIR": str(tmp_path / bound), bound: "1000"})
        try:
            batch = {"routes": {"type": "FeatureCollection", "features": [ROUTE] * 3}, "obstacles": OBSTACLES}
            assert _wait(_async(srv.base + "/ogc", "tighten-batch", batch).headers["location"])["status"] == (
                "successful"
            )
            refused = _async(srv.base + "/ogc", "hull", {"points": OBSTACLES}, Authorization="Bearer other")
            assert refused.status_code == status, refused.text
            # Sync execution keeps nothing, and is still answered.
            sync = httpx.post(
                f"{srv.base}/ogc/processes/hull/execution", json={"inputs": {"points": OBSTACLES}}, timeout=60
            )
            assert sync.status_code == 200
        finally:
            srv.stop()
