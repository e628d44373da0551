"""The solvers as OGC API – Processes: one table, their descriptions, and how a job runs.

Each process is a ``/v1`` endpoint by another door: its inputs are that
endpoint's body members, described from the same pydantic models (so the
two cannot drift), and its one output, ``result``, is the same Feature (a
FeatureCollection for the batches).  A job runs the same pipeline function
in a worker thread of a bounded pool (``STON_JOB_WORKERS``), taking a solve
slot per solve as every request does.  With ``STON_DASK_SCHEDULER`` set, a
batch whose obstacles are one GeoJSON object or one stored layer runs on
that cluster through :mod:`service.pipeline.fleet`, partitioned as ``ston batch``
partitions it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import orjson
from pydantic import BaseModel

from ..pipeline import batch, stages
from ..pipeline.call import Call
from ..pipeline.clock import Clock
from ..problems import CANCELLED, Problem, invalid, problem
from ..settings import Settings
from ..units import LONLAT_CRS
from . import schemas
from .admission import Admission
from .jobs import ACTIVE, DEAD_AFTER_S, HEARTBEAT_S, Job, Jobs, now

log = logging.getLogger("ston.jobs")
CONFORMANCE = (
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/core",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/ogc-process-description",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/json",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/job-list",
    "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/dismiss",
)
JOB_INPUT = "inputs"


@dataclass(frozen=True)
class Process:
    """One process: its id, what it does, the model of its inputs and of its result."""

    id: str
    title: str
    description: str
    request: type[BaseModel]
    result: type[BaseModel]
    mode: str  # tighten, smooth or hull
    is_batch: bool = False

    def solve(
        self,
        inputs: dict[str, Any],
        settings: Settings,
        clock: Clock,
        stop: Callable[[], bool],
        layers: Any,
        progress: Any = None,
    ) -> dict[str, Any]:
        """One route's (or the hull's) answer, by the /v1 endpoint's own pipeline function; a hull
        takes neither stored layers nor progress."""
        mode = stages.MODES[self.mode]
        if not mode.is_path:
            return mode.work(inputs, Call(settings, clock, None, stop))
        return mode.work(inputs, Call(settings, clock, progress, stop, layers))

    def summary(self, base: str) -> dict[str, Any]:
        here = f"{base}/processes/{self.id}"
        return {
            "id": self.id,
            "title": self.title,
            "description": self.description,
            "version": "1.0.0",
            "jobControlOptions": ["sync-execute", "async-execute", "dismiss"],
            "outputTransmission": ["value"],
            "links": [
                {"rel": "self", "type": "application/json", "href": here, "title": "its description"},
                {
                    "rel": "http://www.opengis.net/def/rel/ogc/1.0/execute",
                    "type": "application/json",
                    "href": f"{here}/execution",
                    "title": "execute it",
                },
            ],
        }

    def description_doc(self, base: str) -> dict[str, Any]:
        """The OGC process description, generated from the request and result models."""
        schema = self.request.model_json_schema(ref_template="#/$defs/{model}")
        defs = schema.get("$defs", {})
        required = set(schema.get("required", []))
        inputs = {}
        for name, prop in schema["properties"].items():
            inputs[name] = {
                "title": prop.get("title", name),
                "description": prop.get("description", ""),
                "minOccurs": 1 if name in required else 0,
                "maxOccurs": 1,
                "schema": _inline(prop, defs),
            }
        out = self.result.model_json_schema(ref_template="#/$defs/{model}")
        outputs = {
            "result": {
                "title": "result",
                "description": "the answer /v1 gives to the same body",
                "schema": {
                    **_inline({k: v for k, v in out.items() if k != "$defs"}, out.get("$defs", {})),
                    "contentMediaType": "application/geo+json",
                },
            }
        }
        return {**self.summary(base), "inputs": inputs, "outputs": outputs}


def _inline(node: Any, defs: dict[str, Any], seen: tuple[str, ...] = ()) -> Any:
    """A JSON schema with its ``$ref``s to ``defs`` written out; a reference back into itself (a
    GeometryCollection's) is left open, as any JSON."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            name = ref.rsplit("/", 1)[1]
            if name in seen:
                return {"description": f"a {name} (recursive)"}
            rest = {k: v for k, v in node.items() if k != "$ref"}
            return {**_inline(defs[name], defs, (*seen, name)), **_inline(rest, defs, seen)}
        return {k: _inline(v, defs, seen) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, defs, seen) for v in node]
    return node


PROCESSES: dict[str, Process] = {
    p.id: p
    for p in (
        Process(
            "tighten",
            "Tighten a route",
            "The shortest path homotopic to the route among the obstacles: POST /v1/tighten.",
            schemas.TightenRequest,
            schemas.PathFeature,
            "tighten",
        ),
        Process(
            "smooth",
            "Smooth a route",
            "A smooth shorter path, optionally kept clearance_m from every obstacle: POST /v1/smooth.",
            schemas.SmoothRequest,
            schemas.PathFeature,
            "smooth",
        ),
        Process(
            "hull",
            "Convex hull",
            "The convex hull of every vertex, by STON as a closed band: POST /v1/hull.",
            schemas.HullRequest,
            schemas.HullFeature,
            "hull",
        ),
        Process(
            "tighten-batch",
            "Tighten many routes",
            "Every route of a FeatureCollection against one obstacle set: POST /v1/tighten/batch.",
            schemas.TightenBatch,
            schemas.BatchAnswer,
            "tighten",
            is_batch=True,
        ),
        Process(
            "smooth-batch",
            "Smooth many routes",
            "As tighten-batch, with smooth's options: POST /v1/smooth/batch.",
            schemas.SmoothBatch,
            schemas.BatchAnswer,
            "smooth",
            is_batch=True,
        ),
    )
}


def response_of(doc: Any) -> str:
    """``raw`` (the result itself, the default) or ``document`` (``{"result": ...}``)."""
    return str(doc.get("response", "raw")) if isinstance(doc, dict) else "raw"


RESULT_PIECE = 1 << 20  # a stored result is read and sent a MiB at a time


def as_response_parts(media: str, response: str) -> tuple[bytes, bytes, str]:
    """What goes before and after a stored result to answer as the request asked, and its type."""
    if response == "document":
        return b'{"result":', b"}", "application/json"
    return b"", b"", media


def as_response(body: bytes, media: str, response: str) -> tuple[bytes, str]:
    """The result as the request asked for it."""
    head, tail, media = as_response_parts(media, response)
    return head + body + tail, media


def inputs_of(doc: Any) -> dict[str, Any]:
    """The ``inputs`` of an execute request (OGC API – Processes, /req/core/process-execute-request)."""
    if not isinstance(doc, dict):
        raise invalid("", "the body must be a JSON object with inputs")
    extra = sorted(set(doc) - {"inputs", "outputs", "response", "subscriber"})
    if extra:
        raise invalid(f"/{extra[0]}", "is not a member of an execute request (inputs, outputs, response)")
    if doc.get("response", "raw") not in ("raw", "document"):
        raise invalid("/response", "must be raw or document")
    inputs = doc.get("inputs")
    if not isinstance(inputs, dict):
        raise invalid("/inputs", "is required: an object of the process's inputs")
    return inputs


def within_inputs(p: Problem) -> Problem:
    """A problem of the inputs, its pointers moved under ``/inputs`` where the body has them."""
    errors = [
        {**e, "pointer": f"/{JOB_INPUT}{e['pointer']}"} if e.get("pointer") is not None else e
        for e in p.errors
    ]
    detail = f"/{JOB_INPUT}{p.detail}" if p.detail.startswith("/") else p.detail
    out = Problem(p.status, p.title, detail, kind=p.kind, errors=errors, headers=p.headers)
    return out


def run_one(
    process: Process,
    inputs: dict[str, Any],
    settings: Settings,
    layers: Any,
    *,
    stop: Callable[[], bool],
    progress: Callable[[int, str], None] | None = None,
    slot: Callable[[str, float], Any] | None = None,
) -> tuple[bytes, str]:
    """The process's result for ``inputs``, as bytes and their media type; raises Problem."""
    if process.is_batch:
        b = batch.parse(inputs, process.mode, settings)
        return run_parsed(process, b, settings, layers, stop, progress, slot)

    def sweep(k: int, length: float, _coords: Any = None) -> None:
        if progress is not None:
            progress(0, f"sweep {k}, length {length:,.2f} m")

    if slot is None:
        feature = process.solve(inputs, settings, Clock(), stop, layers, sweep)
    else:
        with slot("single", time.monotonic() + settings.max_job_deadline_ms / 1e3) as got:
            if not got:
                raise CANCELLED
            feature = process.solve(inputs, settings, Clock(), stop, layers, sweep)
    return orjson.dumps(feature), "application/geo+json"


def run_parsed(
    process: Process,
    b: Any,
    settings: Settings,
    layers: Any,
    stop: Callable[[], bool],
    progress: Callable[[int, str], None] | None,
    slot: Callable[[str, float], Any] | None,
) -> tuple[bytes, str]:
    """A parsed batch (:func:`.batch.parse`) run route by route, each under ``slot``, until
    ``stop()`` says its client has gone."""
    n = len(b.routes)
    answers: list[Any] = []
    summary: dict[str, Any] = {}

    def one_slot() -> Any:
        assert slot is not None
        return slot("batch", b.deadline)

    kw = {"slot": one_slot} if slot is not None else {}
    for rec in batch.run(b, settings, layers, stop=stop, **kw):
        props = rec.get("properties") or {}
        if "ston_summary" in props:
            summary = props["ston_summary"]
            continue
        answers.append(rec)
        if progress is not None:
            progress(int(100 * len(answers) / n), f"{len(answers)} of {n} routes")
    doc = {"type": "FeatureCollection", "features": answers, "summary": summary}
    return orjson.dumps(doc), "application/geo+json"


def _on_dask(process: Process, inputs: dict[str, Any], settings: Settings) -> Any:
    """The fleet Spec for a batch job that can run on the Dask cluster, or None."""
    if not (process.is_batch and settings.dask_scheduler):
        return None
    crs = inputs.get("crs")
    if crs not in (None, LONLAT_CRS, "OGC:CRS84"):
        return None  # the fleet works in lon/lat
    from ..pipeline.fleet import Spec
    from ..pipeline.refs import is_reference

    obstacles: Any = inputs.get("obstacles")
    options = dict(inputs.get("options") or {})
    if is_reference(obstacles) and isinstance(obstacles, dict) and set(obstacles) == {"layer"}:
        url = settings.database_url.get_secret_value() if settings.database_url else None
        return Spec(
            process.mode, options, layer=obstacles["layer"], data_dir=settings.data_dir, database_url=url
        )
    if isinstance(obstacles, dict) and "type" in obstacles:
        return Spec(process.mode, options, inline=orjson.dumps(obstacles).decode())
    return None


def _run_dask(
    spec: Any,
    inputs: dict[str, Any],
    settings: Settings,
    progress: Callable[[int, str], None],
    stop: Callable[[], bool],
) -> tuple[bytes, str]:
    from distributed import Client

    from ..pipeline.fleet import run_dask

    b = batch.parse(inputs, spec.mode, settings)  # the whole batch checked first, as locally
    items = list(enumerate(b.routes))
    got: dict[int, Any] = {}
    with Client(settings.dask_scheduler, timeout=30) as client:
        for index, answer in run_dask(spec, items, client):
            got[index] = answer
            progress(
                int(100 * len(got) / len(items)),
                f"{len(got)} of {len(items)} routes, on {settings.dask_scheduler}",
            )
            if stop():
                raise CANCELLED
    answers = [got[i] for i in range(len(items))]
    failed = [i for i, a in enumerate(answers) if (a.get("properties") or {}).get("problem")]
    summary = {
        "routes": len(items),
        "solved": len(items) - len(failed),
        "failed": len(failed),
        "failures": failed,
        "cluster": settings.dask_scheduler,
    }
    return orjson.dumps(
        {"type": "FeatureCollection", "features": answers, "summary": summary}
    ), "application/geo+json"


_REPLACES = [False]  # this process was started in place of a worker that exited
MAX_SETTLED = 10_000  # jobs settled at once by such a worker; any beyond, by whoever reads them


def replacing_a_worker() -> None:
    """Said by the launcher in a worker it starts in place of one that exited (a crash, a kill,
    a recycle), before the app is made: the jobs that worker left are settled at start-up."""
    _REPLACES[0] = True


class Runner:
    """One worker's jobs: a bounded pool, a heartbeat for the running ones, and their stop flags.
    In a worker started in place of one that exited, the jobs that one left are settled as lost
    once they have missed their heartbeats (:data:`~service.web.jobs.DEAD_AFTER_S`)."""

    def __init__(self, jobs: Jobs, settings: Settings, admission: Admission, layers: Any) -> None:
        self.jobs, self.settings, self.admission, self.layers = jobs, settings, admission, layers
        self.pool = ThreadPoolExecutor(max_workers=settings.job_workers, thread_name_prefix="ston-job")
        self.stops: dict[str, threading.Event] = {}
        self._lock = threading.Lock()
        self._beat = threading.Thread(target=self._heartbeat, daemon=True, name="ston-job-heartbeat")
        self._closed = threading.Event()
        self._beat.start()
        if _REPLACES[0]:
            threading.Thread(target=self._settle_the_dead, daemon=True, name="ston-job-settle").start()

    def _settle_the_dead(self) -> None:
        """Every job untouched for DEAD_AFTER_S, once this worker has been up that long: a live
        worker, here or on another replica, touches its own every HEARTBEAT_S."""
        if self._closed.wait(DEAD_AFTER_S + HEARTBEAT_S / 2):
            return
        try:
            for job in self.jobs.untouched(now() - DEAD_AFTER_S, MAX_SETTLED):
                settle(job, self.jobs, DEAD_AFTER_S)
        except Exception:
            log.warning("settling the jobs of a worker that exited failed", exc_info=True)

    def close(self) -> None:
        self._closed.set()
        for ev in list(self.stops.values()):
            ev.set()
        self.pool.shutdown(wait=False, cancel_futures=True)

    def _heartbeat(self) -> None:
        while not self._closed.wait(HEARTBEAT_S):
            with self._lock:
                ids = list(self.stops)
            if ids:
                try:
                    self.jobs.touch(ids)
                except Exception:
                    log.warning("job heartbeat failed", exc_info=True)

    def pending(self) -> int:
        """Jobs this worker holds, waiting for the pool or running: at most STON_MAX_QUEUE."""
        with self._lock:
            return len(self.stops)

    def submit(self, job: Job, process: Process, inputs: dict[str, Any]) -> None:
        stop = threading.Event()
        with self._lock:
            self.stops[job.id] = stop
        self.pool.submit(self._run, job, process, inputs, stop)

    def dismiss(self, job_id: str) -> None:
        with self._lock:
            ev = self.stops.get(job_id)
        if ev is not None:
            ev.set()

    def _run(self, job: Job, process: Process, inputs: dict[str, Any], stop: threading.Event) -> None:
        last = [0.0]

        def progress(pct: int, message: str) -> None:
            if time.monotonic() - last[0] < 0.5 and pct < 100:
                return  # a status write per half second at most
            last[0] = time.monotonic()
            job.progress, job.message, job.updated = max(job.progress, min(pct, 99)), message, now()
            if not self.jobs.save(job):
                stop.set()  # dismissed, perhaps through another worker: stop at the next check

        try:
            current = self.jobs.get(job.id)
            if current is None or current.status not in ACTIVE:
                return  # dismissed while it waited
            job.status, job.started, job.message, job.updated = "running", now(), "started", now()
            self.jobs.save(job)
            spec = _on_dask(process, inputs, self.settings)
            if spec is not None:
                body, media = _run_dask(spec, inputs, self.settings, progress, stop.is_set)
            else:
                body, media = run_one(
                    process,
                    inputs,
                    self.settings,
                    self.layers,
                    stop=stop.is_set,
                    progress=progress,
                    slot=lambda kind, until: self.admission.held(kind, stop.is_set, until),  # type: ignore[arg-type]
                )
            if stop.is_set():
                return
            if len(body) > self.settings.max_job_result_bytes:
                raise problem(
                    "Result too large",
                    f"the result is {len(body)} bytes, above the {self.settings.max_job_result_bytes} a job "
                    "may keep (STON_MAX_JOB_RESULT_BYTES); split the batch, or ask for bends only "
                    '(options.draw: "bends")',
                )
            job.status, job.progress, job.message, job.media = "successful", 100, "done", media
            job.finished = job.updated = now()
            self.jobs.finish(job, body)
        except Problem as p:
            if stop.is_set():
                return  # dismissed: the dismissal wrote the job's status
            job.status, job.message, job.problem = "failed", p.detail, within_inputs(p).body()
            job.finished = job.updated = now()
            self.jobs.finish(job, None)
        except Exception as e:
            log.exception("job %s failed", job.id)
            job.status, job.message = "failed", f"the service failed on this job ({type(e).__name__}: {e})"
            job.problem = problem("Job failed", job.message).body()
            job.finished = job.updated = now()
            self.jobs.finish(job, None)
        finally:
            with self._lock:
                self.stops.pop(job.id, None)


def settle(job: Job, jobs: Jobs, stale_s: float) -> Job:
    """The job as it stands: one left running by a worker that stopped (no heartbeat for
    ``stale_s``) is marked failed, and says so."""
    if job.status in ACTIVE and now() - job.updated > stale_s:
        job.status = "failed"
        job.message = (
            f"the worker running this job stopped (a restart or a crash) {now() - job.updated:.0f} s ago, "
            "before it finished; submit it again"
        )
        job.problem = problem("Job lost", job.message).body()
        job.finished = job.updated = now()
        jobs.finish(job, None)
    return job
