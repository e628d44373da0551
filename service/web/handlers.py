"""The exception handlers: every error leaves the app as an RFC 9457 problem document."""

from __future__ import annotations

import logging

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from ston_core.errors import EngineError

from ..errors import ServiceError
from ..problems import PROBLEM, Problem, at_pointers, from_core, from_service, problem


def problem_response(p: Problem) -> Response:
    return Response(orjson.dumps(p.body()), status_code=p.status, media_type=PROBLEM, headers=p.headers)


def _allowed(request: Request) -> list[str]:
    """The methods some route of the app takes at this path, found by asking the router itself."""
    from starlette.routing import Match

    out = []
    for method in ("GET", "HEAD", "POST", "PUT", "DELETE", "PATCH"):
        scope = {**request.scope, "method": method}
        if any(r.matches(scope)[0] == Match.FULL for r in request.app.router.routes):
            out.append(method)
    return out


def install(app: FastAPI) -> None:
    """Register handlers so that no error leaves as anything but a problem document."""

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> Response:
        request.state.problem = exc.detail[:300]
        return problem_response(exc)

    @app.exception_handler(ServiceError)
    async def _service(request: Request, exc: ServiceError) -> Response:
        # A store's failure that reached here unmapped still gets its row of the table.
        p = from_service(exc)
        request.state.problem = p.detail[:300]
        return problem_response(p)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> Response:
        return problem_response(at_pointers(exc.errors(), skip=1))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        titles = {404: "Not found", 405: "Method not allowed"}
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            # Allow (RFC 9110 15.5.6): every method some route of this path takes.
            headers["Allow"] = ", ".join(_allowed(request)) or headers.get("Allow", "")
        return problem_response(
            Problem(
                exc.status_code, titles.get(exc.status_code, "HTTP error"), str(exc.detail), headers=headers
            )
        )

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception) -> Response:
        # Last resort: still a problem document, never a bare traceback; the
        # traceback goes to the error log under the request's ID.
        rid = getattr(request.state, "request_id", "")
        logging.getLogger("ston.error").error(
            "unhandled error", exc_info=exc, extra={"fields": {"request_id": rid}}
        )
        if isinstance(exc, EngineError):  # the solver's own failure: its row of the error table
            failed = from_core(exc)
            failed.detail += f" (request {rid})"
            return problem_response(failed)
        return problem_response(
            problem("Internal error", f"{type(exc).__name__}: the server failed (request {rid})")
        )
