"""OpenAPI fragments shared by the solver routes.

Bodies are parsed by hand (see :mod:`service.geo`), so their schemas are
declared here rather than inferred from a parameter.
"""

from __future__ import annotations

from typing import Any

from ..schemas import EXAMPLE_HULL, EXAMPLE_SMOOTH, EXAMPLE_TIGHTEN

_EXAMPLES = {"TightenRequest": EXAMPLE_TIGHTEN, "SmoothRequest": EXAMPLE_SMOOTH, "HullRequest": EXAMPLE_HULL}


def request_body(model: str) -> dict[str, Any]:
    return {
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {
                    "schema": {"$ref": f"#/components/schemas/{model}"},
                    "example": _EXAMPLES[model],
                },
                "application/geo+json": {"schema": {"$ref": f"#/components/schemas/{model}"}},
            },
        }
    }


def request_body_ref(model: str) -> dict[str, Any]:
    """A JSON request body documented by a component schema, without an example."""
    schema = {"$ref": f"#/components/schemas/{model}"}
    return {
        "requestBody": {
            "required": True,
            "content": {"application/json": {"schema": schema}, "application/geo+json": {"schema": schema}},
        }
    }


def problem(desc: str) -> dict[str, Any]:
    return {
        "description": desc,
        "content": {"application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}},
    }


def responses(ok: str, model: str) -> dict[int | str, dict[str, Any]]:
    return {
        200: {
            "description": ok,
            "content": {"application/geo+json": {"schema": {"$ref": f"#/components/schemas/{model}"}}},
        },
        400: problem("Malformed JSON"),
        408: problem("The body did not arrive within STON_BODY_TIMEOUT_S"),
        409: problem("A referenced layer is not at the version the request names"),
        413: problem("Body larger than the limit"),
        415: problem("Body not sent as application/json or application/geo+json"),
        422: problem("Invalid or unprocessable input, with JSON pointers"),
        503: problem("Too many requests in flight, or the layer store unreachable; see Retry-After"),
    }
