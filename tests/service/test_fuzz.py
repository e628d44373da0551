"""A fuzz harness on the body parser and the GeoJSON walk: only 4xx problems, never a crash.

Bodies are random bytes, random JSON, and valid requests with random
mutations (types swapped, keys dropped, numbers at the edges of the double
range).  Each goes through the same path a request takes: ``parse_json``,
then the tighten or hull pipeline.  Every outcome must be a feature or a
:class:`~service.problems.Problem` with a 4xx status.

The suite runs a bounded number of examples; ``make fuzz`` runs many more
(``STON_FUZZ_EXAMPLES``).
"""

import copy
import math
import os
import sys

import orjson
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.pipeline.clock import Clock
from service.pipeline.stages import MODES, Call, hull
from service.problems import Problem
from service.settings import Settings
from service.web.body import parse_json
from service.web.schemas import EXAMPLE_HULL, EXAMPLE_TIGHTEN

EXAMPLES = int(os.environ.get("STON_FUZZ_EXAMPLES", "150"))
SETTINGS = Settings(max_deadline_ms=200, default_deadline_ms=200, max_obstacle_vertices=5000)
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    derandomize=os.environ.get("HYPOTHESIS_PROFILE") == "ci",
    suppress_health_check=list(HealthCheck),
)

numbers = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.sampled_from([0, -0.0, 1e308, -1e308, 5e-324, 180, 180.0000001, -90, 90.0000001, 2**53 + 1]),
)
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8))
json_values = st.recursive(
    scalars,
    lambda kids: st.one_of(
        st.lists(kids, max_size=5),
        st.dictionaries(
            st.sampled_from(["type", "coordinates", "geometry", "features", "geometries", "route", "x"]),
            kids,
            max_size=4,
        ),
    ),
    max_leaves=30,
)


def _mutate(doc, data):
    """Replace one node of ``doc`` (chosen by the fuzzer) with a random value, or drop it."""
    doc = copy.deepcopy(doc)
    node = doc
    for _ in range(data.draw(st.integers(0, 6))):
        kids = (
            list(node.items())
            if isinstance(node, dict)
            else list(enumerate(node))
            if isinstance(node, list)
            else []
        )
        kids = [(k, v) for k, v in kids if isinstance(v, (dict, list))]
        if not kids:
            break
        _, node = data.draw(st.sampled_from(kids))
    keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
    if not keys:
        return doc
    k = data.draw(st.sampled_from(keys))
    if isinstance(node, dict) and data.draw(st.booleans()):
        del node[k]
    else:
        node[k] = data.draw(json_values)
    return doc


def _run(raw: bytes, endpoint: str) -> None:
    try:
        doc = parse_json(raw)
        if endpoint == "hull":
            out = hull(doc, Call(SETTINGS, Clock()))
        else:
            out = MODES[endpoint].work(doc, Call(SETTINGS, Clock()))
    except Problem as p:
        assert 400 <= p.status < 500, (p.status, p.detail)
        assert p.detail
        return
    # orjson would write a NaN as null: every number in an answer must be finite.
    _assert_finite(out, "")


def _assert_finite(node, where):
    if isinstance(node, float):
        assert math.isfinite(node), where
    elif isinstance(node, dict):
        for k, v in node.items():
            _assert_finite(v, f"{where}/{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _assert_finite(v, f"{where}/{i}")


@FUZZ
@given(st.binary(max_size=300), st.sampled_from(["tighten", "smooth", "hull"]))
def test_random_bytes(raw, endpoint):
    _run(raw, endpoint)


@FUZZ
@given(json_values, st.sampled_from(["tighten", "hull"]))
def test_random_json(doc, endpoint):
    _run(orjson.dumps(doc), endpoint)


@FUZZ
@given(st.data(), st.sampled_from(["tighten", "smooth", "hull"]))
def test_mutated_valid_requests(data, endpoint):
    base = EXAMPLE_HULL if endpoint == "hull" else EXAMPLE_TIGHTEN
    _run(orjson.dumps(_mutate(base, data)), endpoint)


if __name__ == "__main__":  # pragma: no cover - the long run: make fuzz
    import pytest

    sys.exit(pytest.main(["-q", __file__]))
