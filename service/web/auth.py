"""Who a request is: the operator, by the server's STON_ADMIN_TOKEN, or the address it came from."""

from __future__ import annotations

import hashlib
import hmac

from starlette.requests import Request

from ..settings import Settings


def is_admin(request: Request) -> bool:
    """The request carries ``Authorization: Bearer <STON_ADMIN_TOKEN>`` (compared in constant time)."""
    settings: Settings = request.app.state.settings
    if settings.admin_token is None:
        return False
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    expected = settings.admin_token.get_secret_value().encode()
    return scheme.lower() == "bearer" and hmac.compare_digest(token.strip().encode(), expected)


def client(request: Request) -> str:
    """Who a request is, as far as the server can tell: the operator (by the checked admin token),
    else the address it came from.  Caps count per client."""
    if is_admin(request):
        return "token:" + _hash(request.headers["authorization"])
    return f"addr:{request.client.host if request.client else 'unknown'}"


def owner(request: Request) -> str:
    """Who a job belongs to: its client, and the bearer token sent, if any and not the admin's, as
    a key.  The key keeps a job from others at the same address who do not know it; it never makes
    a new client, or a client could make up a token per job and get round its cap."""
    who = client(request)
    token = request.headers.get("authorization")
    if token and not who.startswith("token:"):
        return f"{who} key:{_hash(token)}"
    return who


def _hash(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]
