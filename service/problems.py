"""RFC 9457 problem documents, with no web framework in sight: the CLI uses them too.

The handlers that answer them over HTTP are in :mod:`service.handlers`.
"""

from __future__ import annotations

from typing import Any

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


def from_core(e: StonError, pointer: str) -> Problem:
    """Core errors are input errors: 422, pointing at the part of the body they concern."""
    if isinstance(e, RouteTouchesObstacleError):
        return invalid("/route", str(e), "Route touches an obstacle")
    if isinstance(e, ClearanceError):
        return invalid("/route", str(e), "Route inside the clearance")
    return invalid(pointer, str(e))
