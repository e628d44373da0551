"""JSON bytes that are kept: framework-free, for the stores, the pipeline and the fleet."""

from __future__ import annotations

from typing import Any

import orjson


def kept_json(value: Any) -> bytes:
    """``orjson.dumps(value)`` for bytes that are kept, many at a time.

    orjson 3.13 hands back each result in the 4 kB buffer it wrote into:
    20 000 small property objects held 82 MB (measured), a copy of each 1.3
    MB.  So whatever is kept per feature is copied to its own size."""
    return bytes(memoryview(orjson.dumps(value)))
