"""Conditional requests on layer versions (RFC 9110 13.1): ETags, If-Match and If-None-Match.

A layer's version is its ETag.  ``If-None-Match`` compares weakly and takes
``*``, weak tags (``W/"..."``) and lists; ``If-Match`` compares strongly, so
a weak tag never matches.  A bare token without quotes is taken as a tag,
as clients that drop the quotes send it.
"""

from __future__ import annotations

import re
from typing import Literal

from ...layers.model import LayerMeta, Match
from ...problems import problem

_TAG = re.compile(r'\s*(W/)?("([^"]*)"|([^\s,"]+))\s*(,|$)')

Tags = list[tuple[bool, str]] | Literal["*"]  # (weak, opaque value) each, or any


def parse(header: str | None) -> Tags | None:
    """An If-Match or If-None-Match value, or None when absent.  400 when it is not one."""
    if header is None:
        return None
    text = header.strip()
    if text == "*":
        return "*"
    tags: list[tuple[bool, str]] = []
    pos = 0
    while pos < len(text):
        m = _TAG.match(text, pos)
        if m is None or m.end() == pos:
            raise problem("Bad precondition", f"{header[:80]!r} is not a list of entity tags or '*'")
        tags.append((m.group(1) is not None, m.group(3) if m.group(3) is not None else m.group(4)))
        pos = m.end()
    if not tags:
        raise problem("Bad precondition", "an empty precondition header names no entity tag")
    return tags


def none_match(tags: Tags | None, current: LayerMeta | None) -> bool:
    """Whether If-None-Match holds a tag of the version in force (weak comparison)."""
    if tags is None or current is None:
        return False
    return tags == "*" or any(v == current.version for _, v in tags)


def strong(tags: Tags | None) -> Match | None:
    """An If-Match as the store checks it: the versions it names strongly, or any."""
    if tags is None:
        return None
    if tags == "*":
        return "*"
    return frozenset(v for weak, v in tags if not weak)


def etag(version: str) -> str:
    return f'"{version}"'
