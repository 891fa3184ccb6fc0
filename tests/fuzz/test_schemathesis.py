"""Property-based fuzzing of every operation in the service's own OpenAPI document (schemathesis).

A bounded number of examples per operation, every default check (no server
error, documented status codes, content types, headers and response schemas,
invalid data rejected) except ``positive_data_acceptance``: a body can fit the
JSON Schema and still be refused with 422 for what a schema cannot say (a `q`
whose length is not the robot's DoF, a frame the robot lacks, a rotation that
is not orthonormal). Robot ids are pinned to a built-in so the compute
endpoints are exercised past the 404.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402

from app.config import Settings  # noqa: E402
from app.main import create_app  # noqa: E402

app = create_app(Settings(data_dir=Path(tempfile.mkdtemp(prefix="kinserve-fuzz-"))))
schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_no_server_error_and_schema_conformance(case: schemathesis.Case) -> None:
    if "robot_id" in (case.path_parameters or {}):
        case.path_parameters["robot_id"] = "planar2"
    response = case.call()
    assert response.status_code < 500, response.text
    case.validate_response(response, excluded_checks=[schemathesis.checks.positive_data_acceptance])
