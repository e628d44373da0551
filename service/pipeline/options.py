"""Each mode's options, validated with these models: one home for their defaults.

The solver's own defaults (``beta``, ``T``, ``epsilon``, ``schedule``) are read
from the core's signatures, so the API, its OpenAPI document, the CLI's help
and a batch's overrides all say what the core does.
"""

from __future__ import annotations

import inspect
from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, field_validator

import ston_core
from ston_core import Schedule

SCHEDULES: tuple[str, ...] = get_args(Schedule)


def _core(fn: Any, name: str) -> Any:
    """The default the core gives ``name`` in ``fn``."""
    return inspect.signature(fn).parameters[name].default


MAX_DEADLINE_MS = 2**53 - 1  # the largest integer every JSON parser reads exactly; the server caps it lower
DRAW_TOLERANCE_M = 0.5  # under a pixel of a web map at street zoom (0.6 m at zoom 18 on the equator)


def whole(v: Any) -> Any:
    """A JSON number with no fraction (``3.0``) is an integer, as JSON Schema counts them."""
    return int(v) if type(v) is float and v.is_integer() else v


class _Options(BaseModel):
    # Strict: a number is a JSON number and a flag a JSON boolean, as the OpenAPI document says;
    # "5" or true for a number is refused rather than read as one.  Integers serve for numbers.
    model_config = ConfigDict(extra="forbid", strict=True)

    max_sweeps: int | None = Field(None, ge=0, le=10_000_000, description="stop after this many sweeps")
    deadline_ms: int | None = Field(
        None,
        ge=1,
        le=MAX_DEADLINE_MS,
        description="stop and answer with the string as it stands; capped by the server maximum",
    )
    snapshots: list[Annotated[int, Field(ge=0, le=10_000_000)]] = Field(
        default_factory=list, max_length=200, description="sweeps to record"
    )
    stream_every: int = Field(
        1,
        ge=1,
        le=100_000,
        description="with Accept: application/geo+json-seq, send the string every this many sweeps "
        "(doubled after each 200 frames, so long runs are thinned, never cut off)",
    )

    @field_validator(
        "max_sweeps", "deadline_ms", "stream_every", "alternatives", mode="before", check_fields=False
    )
    @classmethod
    def _whole_number(cls, v: Any) -> Any:
        return whole(v)

    @field_validator("snapshots", mode="before")
    @classmethod
    def _whole_numbers(cls, v: Any) -> Any:
        return [whole(x) for x in v] if isinstance(v, list) else v


class TightenOptions(_Options):
    beta: float = Field(
        _core(ston_core.tighten, "beta"), gt=0, lt=1, description="learning constant of eq. 5"
    )
    T: float = Field(
        _core(ston_core.tighten, "T"), gt=0, description="sweeps over which alpha doubles (eq. 5)"
    )
    epsilon: float = Field(
        _core(ston_core.tighten, "epsilon"),
        gt=0,
        lt=1,
        description="convergence: largest move / obstacle extent",
    )
    schedule: Schedule = Field(
        _core(ston_core.tighten, "schedule"),
        description="fast: an empty triangle's processor retires and a lone obstacle's is placed at it; "
        "paper: the paper's moves, to the neighbours' midpoint and pulled with alpha = beta (1 + t / T)",
    )
    verify: bool = Field(False, description="compare with the exact shortest homotopic path")
    densify_m: float | None = Field(
        None,
        gt=0,
        deprecated=True,
        description="ignored, and to be removed: lines and polygons are solved exactly on their vertices, "
        "with no samples between them; a request that sends it gets a warning saying so",
    )

    on_crossing: Literal["refuse", "detour"] = Field(
        "refuse",
        description="a route that crosses an obstacle: refuse: 422 naming it; detour: each piece inside an "
        "obstacle is replaced by the shorter way round it (overlapping obstacles gone round as one), then the "
        "whole route is tightened; diagnostics.detours lists what was gone round and the length it added",
    )
    draw: Literal["geodesic", "bends"] = Field(
        "geodesic",
        description="geodesic: points are added along each geodesic of the answer, so that the straight line "
        "between consecutive positions (in lon/lat and in Web Mercator for a lon/lat request, else in the "
        "request's CRS) stays within draw_tolerance_m of it; bends: the bends only, for clients that draw "
        "geodesics themselves.  properties.bends gives the bends' indices in either case",
    )
    draw_tolerance_m: float = Field(
        DRAW_TOLERANCE_M,
        ge=0.01,
        le=100_000,
        description="how far on the ground a straight line between drawn positions may stray from the geodesic",
    )


class SmoothOptions(TightenOptions):
    epsilon: float = Field(
        _core(ston_core.smooth, "epsilon"), gt=0, lt=1, description="coarser than tighten: stops before taut"
    )
    clearance_m: float = Field(
        0.0,
        ge=0,
        description="keep the path at least this many metres on the ground from every obstacle; a route "
        "passing closer is pushed out to it on its own side, except within this distance of an end point",
    )
    schedule: Literal["paper"] = "paper"


class HullOptions(_Options):
    pass


class RouteOptions(TightenOptions):
    alternatives: int = Field(
        1,
        ge=1,
        le=5,
        description="how many paths: the shortest, then the next ones in other homotopy classes",
    )
    clearance_m: float = Field(
        0.0,
        ge=0,
        description="keep every path at least this many metres on the ground from every obstacle: the "
        "obstacles, points included, are grown by it before the channels are searched and the paths made taut",
    )


def describe(model: type[BaseModel], name: str) -> str:
    """An option's description and default, as a CLI's help gives it."""
    f = model.model_fields[name]
    text = f.description or name
    return text if f.default is None else f"{text} (default {f.default})"
