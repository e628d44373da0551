"""Many routes against one obstacle set: ``POST /v1/tighten/batch`` and ``/v1/smooth/batch``.

The obstacles are parsed once.  Inline ones are indexed once, in lon/lat, and
each route takes the features near it, as a stored layer's are fetched
(through the worker's tile cache), so a batch route is answered as a single
request whose obstacles are the features meeting its grown hull.

A route that fails gets its own problem object and does not fail the batch.
Routes not started by the batch's deadline are reported as skipped.  A
batch solves one route at a time and holds one solve slot while it does;
between routes it gives the slot back and takes one again, waiting while
the service is full, so it counts as the work it is doing, never as more.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from typing import Any

from pyproj import CRS

from ..errors import ServiceError
from ..geo import geojson
from ..layers import Layers
from ..problems import CANCELLED, Problem, from_service, invalid, problem
from ..settings import Settings
from . import refs, request, stages
from .clock import Clock, TimeBudget
from .local import Local
from .options import MAX_DEADLINE_MS, whole
from .parse import Item

SUMMARY_FAILURES = 100  # failures listed in the summary; every one is in its own feature


@dataclass
class Batch:
    mode: str
    routes: list[Any]
    obstacles: Any
    crs: CRS  # parsed once for every route
    options: dict[str, Any]
    budget: TimeBudget | None  # the whole batch's, from its parse; None: no limit of its own (the fleet's)
    shared: dict[str, Local] = field(default_factory=dict)
    index: list[int] | None = None  # each route's place in the whole input, when this is a part of it

    @property
    def deadline(self) -> float:
        """The instant no route may start after (``time.monotonic()``), or infinity."""
        return math.inf if self.budget is None else self.budget.deadline


def parse(doc: Any, mode: str, settings: Settings) -> Batch:
    """Check the batch as a whole; each route is checked when its turn comes."""
    if not isinstance(doc, dict):
        raise invalid("", "the body must be a JSON object")
    for k in ("routes", "obstacles"):
        if k not in doc:
            raise invalid(f"/{k}", "is required")
    extra = sorted(set(doc) - {"routes", "obstacles", "crs", "options", "deadline_ms"})
    if extra:
        raise invalid(f"/{extra[0]}", "is not a known member of a batch")
    refs.check_items(doc["obstacles"], "/obstacles")  # once for the batch, not once per route
    fc = doc["routes"]
    if (
        not isinstance(fc, dict)
        or fc.get("type") != "FeatureCollection"
        or not isinstance(fc.get("features"), list)
    ):
        raise invalid("/routes", "must be a FeatureCollection of LineString features")
    routes = fc["features"]
    if not routes:
        raise invalid("/routes/features", "holds no routes")
    if len(routes) > settings.max_batch_routes:
        raise invalid(
            "/routes/features",
            f"{len(routes)} routes is above the batch limit of {settings.max_batch_routes}",
            "Batch too large",
        )
    raw = doc.get("options")
    raw = {} if raw is None else raw
    if not isinstance(raw, dict):
        raise invalid("/options", "must be an object")
    request.options(stages.MODES[mode].options, raw)  # 422 for the whole batch
    ms = whole(doc.get("deadline_ms"))
    if ms is not None and (type(ms) is not int or not 1 <= ms <= MAX_DEADLINE_MS):
        raise invalid("/deadline_ms", f"must be a whole number of milliseconds, from 1 to {MAX_DEADLINE_MS}")
    budget = TimeBudget.asked(ms, settings.default_batch_deadline_ms, settings.max_batch_deadline_ms)
    crs = request.crs(doc, ("obstacles",))
    b = Batch(mode, routes, doc["obstacles"], crs, raw, budget)
    value = doc["obstacles"]
    items = value if isinstance(value, list) else [value]
    for n, item in enumerate(items):
        if refs.is_reference(item):
            continue
        ptr = f"/obstacles/{n}" if isinstance(value, list) else "/obstacles"
        layer = geojson.layer(item, ptr)
        nv = layer.vertex_count()
        if nv > settings.max_obstacle_vertices:
            raise geojson.too_many(nv, settings.max_obstacle_vertices, ptr)
        b.shared[ptr] = Local(layer, crs)
    return b


def _item(b: Batch, i: int, feature: dict[str, Any]) -> Item:
    """Route ``i`` as its stages take it, with the batch's options and its own (its
    ``properties.ston_options``) merged and checked; a problem with one it gave of its own is
    said there."""
    props = feature.get("properties") if isinstance(feature, dict) else None
    own = props.get("ston_options") if isinstance(props, dict) else None
    ptr = f"/routes/features/{i}"
    if own is None:
        return Item(feature, ptr, b.obstacles, b.options, b.crs)
    if not isinstance(own, dict):
        raise invalid(f"{ptr}/properties/ston_options", "must be an object")
    item = Item(feature, ptr, b.obstacles, {**b.options, **own}, b.crs, tuple(str(k) for k in own))
    try:
        request.options(stages.MODES[b.mode].options, item.options)
    except Problem as p:

        def where(at: str) -> str:  # the member where it was given: the batch's, or the route's own
            if not at.startswith("/options/"):
                return at
            rest = at.removeprefix("/options/")
            key = rest.split("/")[0]
            return item.option_at(key) + rest[len(key) :]

        p.repoint(where)
        raise
    return item


def _answer(
    feature: Any, props: dict[str, Any], result: dict[str, Any] | None, problem: Problem | None
) -> dict[str, Any]:
    own = {k: v for k, v in props.items() if k != "ston_options"}
    out: dict[str, Any] = {"type": "Feature"}
    if isinstance(feature, dict) and "id" in feature:
        out["id"] = feature["id"]
    if result is not None:
        out["geometry"] = result["geometry"]
        out["properties"] = {**own, **result["properties"]}
    else:
        assert problem is not None
        out["geometry"] = None
        out["properties"] = {**own, "problem": problem.body()}
    return out


# A solve slot for one route, held while it is solved and given back before its answer is
# written; it yields False (holding none) when none came before the batch had to stop.
Slot = Callable[[], AbstractContextManager[bool]]


@contextmanager
def no_slots() -> Iterator[bool]:
    """For a batch that has its machine to itself (the CLI, a Dask worker)."""
    yield True


def _one(
    b: Batch,
    i: int,
    feature: Any,
    props: dict[str, Any],
    settings: Settings,
    layers: Layers | None,
    stop: Callable[[], bool],
    snapshot_budget: list[int],
    counts: dict[str, int],
    failures: list[dict[str, Any]],
) -> dict[str, Any]:
    """Route ``i`` solved as a single request, or its problem."""
    try:
        item = _item(b, i, feature)
        clock = Clock()
        # What is left of the batch's snapshot budget is this route's limit.
        here = settings.model_copy(update={"max_snapshot_vertices": max(1, snapshot_budget[0])})
        call = stages.Call(here, clock, stop=stop, layers=layers, shared=b.shared, within=b.budget)
        work = stages.MODES[b.mode].item
        assert work is not None  # a batch's mode has its items' work (parse checks the mode)
        result = work(item, call)
        result["properties"]["diagnostics"]["elapsed_ms"] = clock.elapsed_ms()
        for snap in result["properties"]["diagnostics"].get("snapshots") or []:
            snapshot_budget[0] -= len(snap["coordinates"])
        counts["solved"] += 1
        return _answer(feature, props, result, None)
    except (Problem, ServiceError) as e:
        p = from_service(e) if isinstance(e, ServiceError) else e
        if p is CANCELLED:
            raise
        counts["failed"] += 1
        if len(failures) < SUMMARY_FAILURES:
            failures.append(
                {
                    "index": i,
                    "id": feature.get("id") if isinstance(feature, dict) else None,
                    "status": p.status,
                    "title": p.title,
                    "detail": p.detail,
                }
            )
        return _answer(feature, props, None, p)


def run(
    b: Batch,
    settings: Settings,
    layers: Layers | None,
    *,
    stop: Callable[[], bool],
    slot: Slot = no_slots,
) -> Iterator[dict[str, Any]]:
    """Answer each route in input order, then the summary (a Feature with no geometry).

    Each route is solved under a slot of its own and answered after giving it
    back, so a slow reader of the answers holds no slot.  The snapshots of all
    the routes together are bounded by STON_MAX_SNAPSHOT_VERTICES, as one
    request's are."""
    t0 = time.monotonic()
    counts = {"solved": 0, "failed": 0, "skipped": 0}
    failures: list[dict[str, Any]] = []
    skipped: list[int] = []
    snapshot_budget = [settings.max_snapshot_vertices]
    for k, feature in enumerate(b.routes):
        i = b.index[k] if b.index is not None else k
        props = feature.get("properties") if isinstance(feature, dict) else None
        props = props if isinstance(props, dict) else {}
        if stop():
            raise CANCELLED
        answer: dict[str, Any] | None = None
        with slot() as got:
            if got and time.monotonic() < b.deadline:
                answer = _one(b, i, feature, props, settings, layers, stop, snapshot_budget, counts, failures)
        if answer is None:
            counts["skipped"] += 1
            skipped.append(i)
            p = problem("Skipped", "the batch's deadline came before this route was started")
            answer = _answer(feature, props, None, p)
        yield answer
    summary = {
        "routes": len(b.routes),
        **counts,
        "elapsed_ms": round((time.monotonic() - t0) * 1e3, 3),
        "failures": failures,
        "skipped_indices": skipped,
    }
    yield {"type": "Feature", "geometry": None, "properties": {"ston_summary": summary}}
