"""OpenAPI fragments for routes whose bodies are parsed by hand (see :mod:`service.geo.geojson`).

Their schemas cannot be inferred from a parameter, so each fragment names
its model with :func:`ref`, which also records the model; :func:`components`
gives every recorded model's schema for the document's ``components``.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from ..schemas import Problem

_MODELS: dict[str, type[BaseModel]] = {}


def ref(model: type[BaseModel]) -> dict[str, str]:
    """A ``$ref`` to ``model``'s component schema."""
    _MODELS[model.__name__] = model
    return {"$ref": f"#/components/schemas/{model.__name__}"}


def components() -> dict[str, Any]:
    """The component schemas of every model a fragment refers to, and of the models they use."""
    out: dict[str, Any] = {}
    for name, model in sorted(_MODELS.items()):
        js = model.model_json_schema(ref_template="#/components/schemas/{model}")
        out.update(js.pop("$defs", {}))
        out[name] = js
    return out


def request_body(model: type[BaseModel], example: dict[str, Any] | None = None) -> dict[str, Any]:
    """A JSON or GeoJSON request body documented by ``model``, with an example when one is given."""
    json_body: dict[str, Any] = {"schema": ref(model)}
    if example is not None:
        json_body["example"] = example
    return {
        "requestBody": {
            "required": True,
            "content": {"application/json": json_body, "application/geo+json": {"schema": ref(model)}},
        }
    }


def problem_spec(desc: str) -> dict[str, Any]:
    return {"description": desc, "content": {"application/problem+json": {"schema": ref(Problem)}}}


def responses(ok: str, model: type[BaseModel]) -> dict[int | str, dict[str, Any]]:
    return {
        200: {"description": ok, "content": {"application/geo+json": {"schema": ref(model)}}},
        400: problem_spec("Malformed JSON"),
        408: problem_spec("The body did not arrive within STON_BODY_TIMEOUT_S"),
        409: problem_spec("A referenced layer is not at the version the request names"),
        413: problem_spec("Body larger than the limit"),
        415: problem_spec("Body not sent as application/json or application/geo+json"),
        422: problem_spec("Invalid or unprocessable input, with JSON pointers"),
        500: problem_spec("The solver failed on input it should handle: a bug, reported as such"),
        503: problem_spec("Too many requests in flight, or the layer store unreachable; see Retry-After"),
    }
