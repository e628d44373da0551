"""The service's messages in a command-line user's terms: its options as flags, its paths as commands."""

from __future__ import annotations

_CLI_WORDS = (
    (
        "the routes of POST /v1/tighten/batch or /v1/smooth/batch",
        "a routes file to `ston batch tighten|smooth`",
    ),
    ("PUT /v1/layers/", "`ston layer import` NAME FILE: "),
    ('options.on_crossing "detour"', "--on-crossing detour"),
)


def for_cli(message: str) -> str:
    """A service message in a CLI user's terms."""
    for api, cli in _CLI_WORDS:
        if api in message:
            if api.startswith(
                "PUT"
            ):  # "PUT /v1/layers/city creates it" -> "`ston layer import city FILE` creates it"
                head, _, tail = message.partition(api)
                name, _, rest = tail.partition(" ")
                message = f"{head}`ston layer import {name} FILE` {rest}"
            else:
                message = message.replace(api, cli)
    return message
