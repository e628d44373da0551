"""RFC 9457 problem documents, with no web framework in sight: the CLI uses them too.

The handlers that answer them over HTTP are in :mod:`service.web.handlers`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from ston_core.errors import (
    ClearanceError,
    EngineError,
    RouteTouchesObstacleError,
    StonError,
)

from .errors import (
    BadCRS,
    Deadline,
    LayerChanged,
    PreconditionFailed,
    ServiceError,
    StoreBusy,
    StoreFull,
    StoreUnavailable,
    TooMuchData,
    UnknownCRS,
    UnsupportedCRS,
    VersionGone,
)
from .units import CLIENT_CLOSED

PROBLEM = "application/problem+json"
_BASE = "https://ston.example/problems/"


class Problem(Exception):
    """An error answered as ``application/problem+json``.

    ``errors`` is a list of ``{"pointer", "message"}`` where ``pointer`` is a
    JSON pointer (RFC 6901) into the request body.
    """

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        *,
        kind: str | None = None,
        errors: list[dict[str, str]] | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(detail)
        self.status, self.title, self.detail = status, title, detail
        self.kind = kind or title.lower().replace(" ", "-")
        self.errors = errors or []
        self.headers = headers or {}

    def repoint(self, where: Callable[[str], str]) -> None:
        """Each error's pointer moved to ``where(pointer)`` (a member given elsewhere in the
        body than where it was checked), and the detail said again from the errors."""
        for e in self.errors:
            e["pointer"] = where(e["pointer"])
        self.detail = _detail(self.errors) or self.detail

    def body(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "type": self.kind if self.kind.startswith("http") else _BASE + self.kind,
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
        }
        if self.errors:
            doc["errors"] = self.errors
        return doc


# Every problem the service raises by name rather than from an exception,
# title -> status, each given once; :func:`problem` makes them, and
# tests/test_structure.py checks that every title the code names is here.
KINDS: dict[str, int] = {
    "Bad precondition": 400,
    "Bad request": 400,
    "Invalid parameter": 400,
    "Malformed JSON": 400,
    "Unauthorised": 401,
    "Layer writes disabled": 403,
    "No such job": 404,
    "No such process": 404,
    "Result not ready": 404,
    "Unknown feature": 404,
    "Unknown layer": 404,
    "Request timeout": 408,
    "Layer version conflict": 409,
    "Feature too large": 413,
    "Layer too large": 413,
    "Payload too large": 413,
    "Result too large": 413,
    "Unsupported media type": 415,
    "Clearance cannot be kept": 422,
    "Conflicting CRS": 422,
    "Invalid layer name": 422,
    "Invalid request": 422,
    "No path": 422,
    "Search too large": 422,
    "Non-finite number": 422,
    "Projection failed": 422,
    "Route crosses an obstacle": 422,
    "Unknown CRS": 422,
    "Unknown field": 422,
    "Invalid filter": 422,
    "Several layers": 422,
    "Unreadable file": 422,
    "Too many jobs": 429,
    "Results kept too large": 429,
    "Internal error": 500,
    "Job failed": 500,
    "Path failed its check": 500,
    "Docs not built": 503,
    "Job lost": 503,
    "Map page not built": 503,
    "Service busy": 503,
    "Skipped": 503,
    "Job store full": 507,
    "Client closed request": CLIENT_CLOSED,
}


def problem(title: str, detail: str, **kw: Any) -> Problem:
    """The problem of :data:`KINDS` called ``title``, with its status."""
    return Problem(KINDS[title], title, detail, **kw)


# A client that hung up gets nothing; the status is what the access log records.
CANCELLED = problem("Client closed request", "the client closed the connection before the answer")


def at_pointers(errors: Any, under: str = "", skip: int = 0) -> Problem:
    """A 422 from pydantic's validation errors, each at its JSON pointer below ``under``
    (``skip`` leading members of each location dropped: FastAPI's ``body``)."""
    errs = [
        {
            "pointer": under + "/" + "/".join(str(p) for p in e.get("loc", ())[skip:]),
            "message": str(e.get("msg")),
        }
        for e in errors
    ]
    return problem("Invalid request", _detail(errs) or "invalid request", errors=errs)


def _detail(errors: list[dict[str, str]]) -> str:
    """A detail that says every error where it is."""
    return "; ".join(f"{e['pointer']}: {e['message']}" for e in errors)


def quote(value: object, n: int = 80) -> str:
    """A client's value as a message quotes it: never more than a short prefix of it."""
    text = repr(value)
    return text if len(text) <= n else text[:n] + "..."


def invalid(pointer: str, message: str, title: str = "Invalid request") -> Problem:
    """A 422 naming one place in the body."""
    return Problem(
        422, title, f"{pointer or '/'}: {message}", errors=[{"pointer": pointer, "message": message}]
    )


@dataclass(frozen=True)
class Place:
    """A point a message names, in the request's CRS: quoted in the text, and given as GeoJSON."""

    xy: tuple[float, float]
    crs: str  # e.g. ``EPSG:4326``
    geographic: bool

    def __str__(self) -> str:
        x, y = self.xy
        digits = f"[{x:.7g}, {y:.7g}]" if self.geographic else f"[{x:.3f}, {y:.3f}]"
        return f"{digits} ({self.crs})"

    def entry(self) -> dict[str, Any]:
        """What a problem's ``errors`` entry adds: ``at`` (a GeoJSON Point) and its ``crs``."""
        return {"at": {"type": "Point", "coordinates": list(self.xy)}, "crs": self.crs}


@dataclass(frozen=True)
class Obstacle:
    """An obstacle as a message names it, in the request's own terms."""

    pointer: str  # JSON pointer to its feature, e.g. ``/obstacles/features/3``
    name: str  # e.g. ``feature 3 (id 'h3') of layer 'city'``
    at: Place | None = None  # the point concerned

    def entry(self, message: str) -> dict[str, Any]:
        return {"pointer": self.pointer, "message": message} | (self.at.entry() if self.at else {})


class Row(NamedTuple):
    """One row of the error table: an exception class and the problem that answers it."""

    cls: type[Exception]
    status: int
    title: str
    pointer: str | None = None  # where it points when nothing better is known
    retry_after: int | None = None  # seconds, for the Retry-After header


# Exception -> problem.  The first row whose class matches wins; StonError
# catches the rest of the core's input errors.
ERRORS: tuple[Row, ...] = (
    Row(RouteTouchesObstacleError, 422, "Route touches an obstacle", "/route"),
    Row(ClearanceError, 422, "Route inside the clearance", "/route"),
    Row(StonError, 422, "Invalid request"),
    Row(EngineError, 500, "Solver failure"),
    Row(StoreUnavailable, 503, "Layer store unavailable", retry_after=5),
    Row(StoreBusy, 503, "Layer store busy", retry_after=1),
    Row(StoreFull, 507, "Layer store full"),
    Row(PreconditionFailed, 412, "Precondition failed"),
    Row(VersionGone, 409, "Layer changed"),
    Row(LayerChanged, 409, "Layer changed"),
    Row(TooMuchData, 422, "Too many obstacle vertices", "/obstacles"),
    Row(Deadline, 503, "Deadline passed", retry_after=1),
    Row(UnknownCRS, 422, "Unknown CRS"),
    Row(UnsupportedCRS, 422, "Unsupported CRS"),
    Row(BadCRS, 422, "Invalid request"),
)


def row(e: Exception) -> Row:
    return next(r for r in ERRORS if isinstance(e, r.cls))


def from_service(e: ServiceError, pointer: str | None = None) -> Problem:
    """The problem answering a failure of the stores, of a bound on their work, or of what a request
    named (a CRS), from :data:`ERRORS`; ``pointer``: where in the body, for a 422."""
    r = row(e)
    headers = {"Retry-After": str(r.retry_after)} if r.retry_after is not None else {}
    detail = str(e)
    if isinstance(e, StoreUnavailable):
        detail += "; requests with inline obstacles are not affected"
    if isinstance(e, PreconditionFailed) and e.current is not None:
        headers["ETag"] = f'"{e.current}"'
    pointer = pointer or getattr(e, "pointer", None) or r.pointer
    if pointer is not None and r.status == 422:
        return Problem(
            r.status, r.title, f"{pointer}: {detail}", errors=[{"pointer": pointer, "message": detail}]
        )
    return Problem(r.status, r.title, detail, headers=headers)


def from_core(
    e: StonError | EngineError, pointer: str = "", locate: Callable[[int], Obstacle] | None = None
) -> Problem:
    """The problem answering a core exception, from :data:`ERRORS`.

    ``pointer`` is the part of the body the call concerned; ``locate(i)``
    names the obstacle behind the solver's obstacle point ``i``, for the
    errors that carry one."""
    status, title, where = row(e)[1:4]
    if status >= 500:
        return Problem(
            status, title, f"the solver failed on this input ({type(e).__name__}: {e}); please report it"
        )
    obstacle = getattr(e, "obstacle_index", None)
    if locate is None or obstacle is None:
        return invalid(where or pointer, str(e), title)
    how = "touches" if isinstance(e, RouteTouchesObstacleError) else "comes within the clearance of"
    return touches(locate(int(obstacle)), getattr(e, "segment_index", None), how, title)


def touches(
    ob: Obstacle, segment: int | None = None, how: str = "touches", title: str = "Route touches an obstacle"
) -> Problem:
    """The route, at ``segment`` when it is known, meets an obstacle: 422 naming both."""
    message = f"the route {f'segment {segment} ' if segment is not None else ''}{how} {ob.name} at {ob.at}"
    return Problem(
        422,
        title,
        f"/route: {message}",
        errors=[
            {"pointer": "/route", "message": message} | (ob.at.entry() if ob.at else {}),
            ob.entry("touched"),
        ],
    )


def crosses(ob: Obstacle, how: str) -> Problem:
    """The route as sent crosses or runs inside an obstacle (``how`` says which), first at ``ob.at``."""
    message = f"the route {how} {ob.name}" + (f" at {ob.at}" if ob.at else "")
    if how in ("crosses or touches", "enters the interior of"):
        message += '; options.on_crossing "detour" takes it round'

    return problem(
        "Route crosses an obstacle",
        f"{ob.pointer}: {message}",
        errors=[ob.entry(message)],
    )


def uncertified(ob: Obstacle, how: str) -> Problem:
    """The solver's answer failed the shapely check it must pass: never sent as a path.

    By the theorem of :mod:`service.geo.obstacles` this cannot happen; if it
    does, it is the service's fault, and the feature and point are named so
    the case can become a test."""
    message = f"the solver's path {how} {ob.name} at {ob.at}; the answer is withheld: please report it"
    return problem(
        "Path failed its check",
        f"{ob.pointer}: {message}",
        errors=[ob.entry(message)],
    )
