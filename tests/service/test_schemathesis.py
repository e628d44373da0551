"""Property-based API tests from the app's own OpenAPI document.

schemathesis generates requests for every operation (bounded and
derandomised, so a failure reproduces) and checks that no answer is a 5xx,
that each answer's status, content type and body are the ones the document
declares.  Generated JSON is always finite; the raw-body tests in
``test_hostile.py`` cover what it cannot send.
"""

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import load_all_checks
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.settings import Settings
from service.web.app import create_app

load_all_checks()
# Generated options may ask for millions of sweeps; a short server-side cap
# on the deadline keeps each example fast without changing what is checked.
schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(Settings(max_deadline_ms=300)))

CHECKS = [
    schemathesis.checks.not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


@schema.parametrize()
@settings(
    max_examples=25,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=list(HealthCheck),
)
def test_api_conforms_to_its_openapi(case):
    case.call_and_validate(checks=CHECKS)
