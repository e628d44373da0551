"""Security headers on every answer: a Content-Security-Policy, nosniff, no framing, no referrer.

The map page and the docs load only the service's own files (Leaflet,
Swagger UI and ReDoc are shipped in the package) and run no inline script,
so their policy allows scripts, styles and connections from the service
itself and nothing else; the page's background tiles, when
``STON_TILE_URL`` names a tile server, come from that server's origin.
Inline styles are allowed: Leaflet and ReDoc set them as they draw.  Every
other answer (JSON, GeoJSON, problems) may load nothing at all.  Nothing
may frame any of them.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

_COMMON = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cross-origin-opener-policy", b"same-origin"),
]
_API = "default-src 'none'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"


def page_policy(tile_url: str | None) -> str:
    """The policy of the HTML pages (the map, /docs, /redoc)."""
    tiles = ""
    if tile_url:
        parts = urlsplit(tile_url.replace("{s}", "a"))
        if parts.scheme in ("http", "https") and parts.netloc:
            host = parts.netloc
            if tile_url.split("//", 1)[-1].startswith("{s}."):
                host = "*." + host.split(".", 1)[1]  # Leaflet's {s} subdomains
            tiles = f" {parts.scheme}://{host}"
    return (
        "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
        f"img-src 'self' data: blob:{tiles}; connect-src 'self'; font-src 'self' data:; "
        "worker-src 'self' blob:; object-src 'none'; frame-ancestors 'none'; base-uri 'none'; "
        "form-action 'self'"
    )


class SecurityHeaders:
    """ASGI middleware: the headers above on every response, whatever produced it."""

    def __init__(self, app: ASGIApp, tile_url: str | None = None) -> None:
        self.app = app
        self.page = page_policy(tile_url).encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                html = any(k.lower() == b"content-type" and v.startswith(b"text/html") for k, v in headers)
                extra = [*_COMMON, (b"content-security-policy", self.page if html else _API.encode())]
                headers += [(k, v) for k, v in extra if k not in names]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
