"""RFC 9457 problem documents, and the one table mapping exceptions to status codes."""

from __future__ import annotations

import logging
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from ston_core.errors import ClearanceError, RouteTouchesObstacleError, StonError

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

    def body(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "type": _BASE + self.kind,
            "title": self.title,
            "status": self.status,
            "detail": self.detail,
        }
        if self.errors:
            doc["errors"] = self.errors
        return doc


# A client that hung up gets nothing; the status is what the access log records.
CANCELLED = Problem(499, "Client closed request", "the client closed the connection before the answer")


def quote(value: object, n: int = 80) -> str:
    """A client's value as a message quotes it: never more than a short prefix of it."""
    text = repr(value)
    return text if len(text) <= n else text[:n] + "..."


def invalid(pointer: str, message: str, title: str = "Invalid request") -> Problem:
    """A 422 naming one place in the body."""
    return Problem(
        422, title, f"{pointer or '/'}: {message}", errors=[{"pointer": pointer, "message": message}]
    )


def problem_response(p: Problem) -> Response:
    return Response(orjson.dumps(p.body()), status_code=p.status, media_type=PROBLEM, headers=p.headers)


def from_core(e: StonError, pointer: str) -> Problem:
    """Core errors are input errors: 422, pointing at the part of the body they concern."""
    if isinstance(e, RouteTouchesObstacleError):
        return invalid("/route", str(e), "Route touches an obstacle")
    if isinstance(e, ClearanceError):
        return invalid("/route", str(e), "Route inside the clearance")
    return invalid(pointer, str(e))


def install(app: FastAPI) -> None:
    """Register handlers so that no error leaves as anything but a problem document."""

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> Response:
        request.state.problem = exc.detail[:300]
        return problem_response(exc)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> Response:
        errs = [
            {"pointer": "/" + "/".join(str(p) for p in e.get("loc", ())[1:]), "message": str(e.get("msg"))}
            for e in exc.errors()
        ]
        detail = "; ".join(f"{e['pointer']}: {e['message']}" for e in errs) or "invalid request"
        return problem_response(Problem(422, "Invalid request", detail, errors=errs))

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> Response:
        titles = {404: "Not found", 405: "Method not allowed"}
        return problem_response(
            Problem(exc.status_code, titles.get(exc.status_code, "HTTP error"), str(exc.detail))
        )

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception) -> Response:
        # Last resort: still a problem document, never a bare traceback; the
        # traceback goes to the error log under the request's ID.
        rid = getattr(request.state, "request_id", "")
        logging.getLogger("ston.error").error(
            "unhandled error", exc_info=exc, extra={"fields": {"request_id": rid}}
        )
        return problem_response(
            Problem(500, "Internal error", f"{type(exc).__name__}: the server failed (request {rid})")
        )
