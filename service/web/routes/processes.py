"""OGC API – Processes, Part 1 (Core, OGC Process Description, JSON, Job list, Dismiss), under ``/ogc``.

``/ogc/processes`` lists the solvers (:data:`service.web.processes.PROCESSES`);
``POST /ogc/processes/{id}/execution`` runs one with ``{"inputs": {...}}``,
whose members are the ``/v1`` body's.  Without ``Prefer: respond-async``
the answer is the result itself, as ``/v1`` answers; with it, 201 and a job
at ``/ogc/jobs/{id}``, with its status and progress, its results at
``/ogc/jobs/{id}/results`` once it has them, and ``DELETE`` to dismiss it.
Jobs are kept in the layer store (:mod:`service.web.jobs`), so any worker or
replica answers for them.  A client has at most ``STON_MAX_JOBS_PER_CLIENT``
jobs accepted or running (429 beyond); finished ones are kept
``STON_JOB_RETENTION_S``.
"""

from __future__ import annotations

import threading
from collections.abc import AsyncIterator
from typing import Any

import anyio
import orjson
from fastapi import APIRouter, Request
from starlette.responses import Response, StreamingResponse

from ...pipeline import batch
from ...problems import CANCELLED, Problem, problem
from ...settings import Settings
from .. import auth
from ..body import parse_json, paused
from ..jobs import Job, Jobs, now
from ..processes import (
    PROCESSES,
    RESULT_PIECE,
    Process,
    Runner,
    as_response,
    as_response_parts,
    inputs_of,
    response_of,
    run_parsed,
    settle,
    within_inputs,
)
from ..runner import GEOJSON, read_body, solve, watched
from . import _ogc
from ._docs import problem_spec

router = APIRouter(prefix="/ogc", tags=["OGC API – Processes"])

_EXC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"
JSON = "application/json"
MAX_LISTED = 100


def _no_process(name: str) -> Problem:
    return problem(
        "No such process",
        f"there is no process {name[:60]!r}; the processes are {', '.join(PROCESSES)}",
        kind=_EXC + "no-such-process",
    )


def _no_job(job_id: str) -> Problem:
    return problem("No such job", f"there is no job {job_id[:60]!r}", kind=_EXC + "no-such-job")


def _process(name: str) -> Process:
    p = PROCESSES.get(name)
    if p is None:
        raise _no_process(name)
    return p


def _jobs(request: Request) -> Jobs:
    return request.app.state.jobs


def _runner(request: Request) -> Runner:
    return request.app.state.runner


def _owner(request: Request) -> str:
    return auth.owner(request)


def _json(doc: Any, status: int = 200, **headers: str) -> Response:
    return Response(orjson.dumps(doc), status_code=status, media_type=JSON, headers=headers)


@router.get(
    "/processes",
    summary="The processes: tighten, smooth, hull and the batches",
    response_class=Response,
    responses=_ogc.BAD,
    openapi_extra=_ogc.params(_ogc.LIST_PARAMS),
)
async def processes(request: Request) -> Response:
    q = _ogc.query(request, _ogc.LIST_PARAMS)
    limit = _ogc.whole_number(q, "limit", 1, _ogc.MAX_ROW) or len(PROCESSES)
    base = _ogc.base_url(request)
    doc = {
        "processes": [p.summary(base) for p in list(PROCESSES.values())[:limit]],
        "links": [{"rel": "self", "type": JSON, "href": f"{base}/processes", "title": "the processes"}],
    }
    return _ogc.answer(request, doc, "Processes")


@router.get(
    "/processes/{name}",
    summary="One process's description: its inputs and output, from the /v1 models",
    response_class=Response,
    responses={**_ogc.BAD, 404: problem_spec("No such process")},
    openapi_extra=_ogc.params(_ogc.F_ONLY),
)
async def process(request: Request, name: str) -> Response:
    _ogc.query(request, _ogc.F_ONLY)
    return _ogc.answer(request, _process(name).description_doc(_ogc.base_url(request)), name)


@router.post(
    "/processes/{name}/execution",
    summary="Run a process: the result at once, or a job with Prefer: respond-async",
    response_class=Response,
    responses={
        200: {"description": "The result, as /v1 answers the same body", "content": {GEOJSON: {}}},
        201: {"description": "A job was made: its status, and Location"},
        400: problem_spec("Malformed JSON"),
        404: problem_spec("No such process"),
        408: problem_spec("The body did not arrive within STON_BODY_TIMEOUT_S"),
        409: problem_spec("A referenced layer is not at the version the inputs name"),
        413: problem_spec("Body larger than the limit"),
        415: problem_spec("Body not sent as application/json or application/geo+json"),
        422: problem_spec("Invalid inputs, with pointers under /inputs"),
        429: problem_spec(
            "This client has as many jobs accepted or running, or kept, or as many bytes of results "
            "kept, as it may"
        ),
        503: problem_spec("Too many requests in flight; see Retry-After"),
        507: problem_spec("The results of all jobs kept take as many bytes as the server keeps"),
    },
)
async def execute(request: Request, name: str) -> Response:
    p = _process(name)
    settings: Settings = request.app.state.settings
    layers = request.app.state.layers
    if "respond-async" in request.headers.get("prefer", "").lower():
        return await _execute_async(request, p, settings)
    if not p.is_batch:
        mode = ["raw"]

        def work(doc: Any, s: Any, clock: Any, stop: Any, progress: Any = None) -> dict[str, Any]:
            inputs = inputs_of(doc)
            mode[0] = response_of(doc)
            try:
                return p.solve(inputs, s, clock, stop, layers, progress)
            except Problem as e:
                raise within_inputs(e) from None

        answer = await solve(request, work)
        if mode[0] == "document":
            body, media = as_response(bytes(answer.body), GEOJSON, "document")
            return Response(
                body, media_type=media, headers={"Server-Timing": answer.headers.get("server-timing", "")}
            )
        return answer
    # As /v1/tighten/batch runs: the parse under a batch slot (503 at once when none is to be
    # had), then a slot per route, and the client's hang-up stops it between routes.
    admission = request.app.state.admission
    raw = [await read_body(request, settings.max_body_bytes)]

    def parse() -> tuple[Any, str]:
        doc = parse_json(raw.pop())
        try:
            return batch.parse(inputs_of(doc), p.mode, settings), response_of(doc)
        except Problem as e:
            raise within_inputs(e) from None

    async with admission.slot("batch"):
        b, response = await anyio.to_thread.run_sync(paused, parse)
    gone = threading.Event()

    def slot(kind: str, until: float) -> Any:
        return admission.held(kind, gone.is_set, until)

    def run() -> tuple[bytes, str]:
        try:
            return as_response(*run_parsed(p, b, settings, layers, gone.is_set, None, slot), response)
        except Problem as e:
            raise within_inputs(e) from None

    body, media = await watched(request, gone, run)
    if gone.is_set():
        raise CANCELLED
    return Response(body, media_type=media)


async def _execute_async(request: Request, p: Process, settings: Settings) -> Response:
    raw = await read_body(request, settings.max_body_bytes)
    doc = await anyio.to_thread.run_sync(parse_json, raw)
    inputs, response = inputs_of(doc), response_of(doc)
    jobs, owner, runner = _jobs(request), _owner(request), _runner(request)
    client = auth.client(request)

    def create() -> Job:
        jobs.purge(now() - settings.job_retention_s)
        if jobs.active(client) >= settings.max_jobs_per_client:
            # Jobs that a worker which stopped (killed, say) left running count no more: settled
            # as failed before the count is final, not only when the client lists its jobs.
            for j in jobs.owned(owner, MAX_LISTED):
                settle(j, jobs, settings.job_stale_s)
        if jobs.active(client) >= settings.max_jobs_per_client:
            raise problem(
                "Too many jobs",
                f"this client has {settings.max_jobs_per_client} jobs accepted or running, the most it may; "
                "wait for one to finish, or dismiss one (DELETE /ogc/jobs/{id})",
                headers={"Retry-After": "5"},
            )
        count, kept = jobs.kept(client)
        if count >= settings.max_jobs_kept_per_client:
            raise problem(
                "Too many jobs",
                f"this client has {count} jobs kept, the most it may; dismiss some (DELETE /ogc/jobs/{{id}}) "
                f"or wait for them to be forgotten ({settings.job_retention_s} s after they end)",
                headers={"Retry-After": "60"},
            )
        if kept >= settings.max_job_bytes_per_client:
            raise problem(
                "Results kept too large",
                f"this client's kept results take {kept} bytes, the most it may is "
                f"{settings.max_job_bytes_per_client}; dismiss some jobs (DELETE /ogc/jobs/{{id}})",
                headers={"Retry-After": "60"},
            )
        if jobs.kept_bytes() >= settings.max_job_bytes:
            raise problem(
                "Job store full",
                f"the kept results of all jobs take {settings.max_job_bytes} bytes or more, the most this "
                "server keeps; submit again once some are dismissed or forgotten",
            )
        if runner.pending() >= settings.max_queue:
            raise problem(
                "Service busy",
                f"this worker has {runner.pending()} jobs waiting or running, the most it takes; retry shortly",
                headers={"Retry-After": "5"},
            )
        job = Job.new(p.id, owner, response)
        jobs.create(job)
        return job

    job = await anyio.to_thread.run_sync(request.app.state.layers.call, create)
    base = _ogc.base_url(request)
    info = job.status_info(base)  # as accepted: the runner's thread changes the job from here on
    _runner(request).submit(job, p, inputs)
    return _json(info, 201, Location=f"{base}/jobs/{job.id}")


async def _job_or_404(request: Request, job_id: str) -> Job:
    jobs: Jobs = _jobs(request)
    settings: Settings = request.app.state.settings

    def get() -> Job | None:
        job = jobs.get(job_id)
        return settle(job, jobs, settings.job_stale_s) if job is not None else None

    job = await anyio.to_thread.run_sync(request.app.state.layers.call, get)
    # A job is read, its result fetched and it is dismissed by whoever asked for it (the same
    # bearer token, or without one the same address), on any worker or replica.  To anyone
    # else it does not exist: a 404, as for an id never given, so ids reveal nothing.
    if job is None or job.status == "dismissed" or job.owner != _owner(request):
        raise _no_job(job_id)
    return job


@router.get(
    "/jobs",
    summary="This client's jobs, newest first",
    response_class=Response,
    responses=_ogc.BAD,
    openapi_extra=_ogc.params(_ogc.LIST_PARAMS),
)
async def job_list(request: Request) -> Response:
    q = _ogc.query(request, _ogc.LIST_PARAMS)
    limit = min(_ogc.whole_number(q, "limit", 1, _ogc.MAX_ROW) or MAX_LISTED, MAX_LISTED)
    jobs, owner, settings = _jobs(request), _owner(request), request.app.state.settings
    base = _ogc.base_url(request)

    def listed() -> list[Job]:
        return [settle(j, jobs, settings.job_stale_s) for j in jobs.owned(owner, limit)]

    found = await anyio.to_thread.run_sync(request.app.state.layers.call, listed)
    doc = {
        "jobs": [j.status_info(base) for j in found if j.status != "dismissed"],
        "links": [{"rel": "self", "type": JSON, "href": f"{base}/jobs", "title": "your jobs"}],
    }
    return _ogc.answer(request, doc, "Jobs")


@router.get(
    "/jobs/{job_id}",
    summary="A job's status and progress",
    response_class=Response,
    responses={**_ogc.BAD, 404: problem_spec("No such job")},
    openapi_extra=_ogc.params(_ogc.F_ONLY),
)
async def job_status(request: Request, job_id: str) -> Response:
    _ogc.query(request, _ogc.F_ONLY)
    job = await _job_or_404(request, job_id)
    return _ogc.answer(request, job.status_info(_ogc.base_url(request)), f"Job {job.id}")


@router.get(
    "/jobs/{job_id}/results",
    summary="A job's result, once it has one",
    response_class=Response,
    responses={
        **_ogc.BAD,
        200: {"description": "The result, as /v1 answers", "content": {GEOJSON: {}}},
        404: problem_spec("No such job, or its result is not ready"),
    },
    openapi_extra=_ogc.params(_ogc.F_ONLY),
)
async def job_results(request: Request, job_id: str) -> Response:
    _ogc.query(request, _ogc.F_ONLY)
    job = await _job_or_404(request, job_id)
    if job.status == "failed":
        doc = job.problem or problem("Job failed", job.message).body()
        return Response(
            orjson.dumps(doc), status_code=int(doc.get("status", 500)), media_type="application/problem+json"
        )
    if job.status != "successful":
        raise problem(
            "Result not ready",
            f"job {job.id} is {job.status} ({job.progress}%: {job.message}); poll /ogc/jobs/{job.id}",
            kind=_EXC + "result-not-ready",
        )
    jobs, call = _jobs(request), request.app.state.layers.call
    size = await anyio.to_thread.run_sync(call, jobs.result_size, job.id)
    if size is None:
        raise _no_job(job_id)
    head, tail, media = as_response_parts(job.media, job.response)

    async def pieces() -> AsyncIterator[bytes]:
        # A piece at a time from the store, so that a large result is never held whole.
        yield head
        for start in range(0, size, RESULT_PIECE):
            yield await anyio.to_thread.run_sync(call, jobs.result_part, job.id, start, RESULT_PIECE)
        yield tail

    return StreamingResponse(
        pieces(), media_type=media, headers={"Content-Length": str(len(head) + size + len(tail))}
    )


@router.delete(
    "/jobs/{job_id}",
    summary="Dismiss a job: stop it if it runs, and drop it and its result",
    response_class=Response,
    responses={404: problem_spec("No such job")},
)
async def dismiss(request: Request, job_id: str) -> Response:
    job = await _job_or_404(request, job_id)
    jobs = _jobs(request)
    _runner(request).dismiss(job.id)
    job.status, job.message, job.updated = "dismissed", "dismissed", now()
    job.finished = job.finished or job.updated
    await anyio.to_thread.run_sync(request.app.state.layers.call, jobs.finish, job, None)
    info = job.status_info(_ogc.base_url(request))
    await anyio.to_thread.run_sync(request.app.state.layers.call, jobs.delete, job.id)
    return _json(info)
