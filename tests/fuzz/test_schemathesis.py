"""Property-based fuzzing of every operation in the service's own OpenAPI document (schemathesis).

A bounded number of examples per operation, every default check (no server
error, documented status codes, content types, headers and response schemas,
invalid data rejected, with 413 counted as a rejection) except ``positive_data_acceptance``: a body can fit the
JSON Schema and still be refused with 422 for what a schema cannot say (a `q`
whose length is not the robot's DoF, a frame the robot lacks, a rotation that
is not orthonormal). Robot ids are pinned to a built-in so the compute
endpoints are exercised past the 404 (the dynamics endpoints to one with
inertial data, the PUMA 560, so they are exercised past the 422); compute operations also get
application/x-npy bodies (valid arrays of every shape and dtype, truncated
files, arbitrary bytes).
"""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import numpy as np
import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402
from schemathesis.config import SchemathesisConfig  # noqa: E402

from app.config import Settings  # noqa: E402
from app.main import create_app  # noqa: E402


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


# Bodies for the application/x-npy request variant: arrays of any small shape and dtype (NaN, ±∞, booleans,
# complex and integers included), the same cut short, and arbitrary bytes.
_arrays = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.float32, np.int32, np.bool_, np.complex128]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
).map(_npy)
schemathesis.openapi.media_type(
    "application/x-npy", st.one_of(_arrays, _arrays.map(lambda b: b[: len(b) // 2]), st.binary(max_size=300))
)

app = create_app(Settings(data_dir=Path(tempfile.mkdtemp(prefix="kinserve-fuzz-"))))
# Invalid data must be refused with one of schemathesis' usual statuses, or 413: a request's cost is checked from
# its counts before the rest of it is validated (an IK batch's from len(targets), max_iterations and restarts), so
# an invalid request that is also too costly answers 413, the limit, first.
REJECTED = ["400", "401", "403", "404", "405", "406", "409", "413", "415", "422", "428", "429", "5xx"]
CONFIG = SchemathesisConfig.from_dict({"checks": {"negative_data_rejection": {"expected-statuses": REJECTED}}})
schema = schemathesis.openapi.from_asgi("/openapi.json", app, config=CONFIG)
DYNAMICS = {"inverse-dynamics", "mass-matrix", "dynamics-terms", "forward-dynamics"}


@schema.parametrize()
@settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_no_server_error_and_schema_conformance(case: schemathesis.Case) -> None:
    if "robot_id" in (case.path_parameters or {}):
        dynamic = case.path.rsplit("/", 1)[-1] in DYNAMICS
        case.path_parameters["robot_id"] = "puma560" if dynamic else "planar2"
    response = case.call()
    assert response.status_code < 500, response.text
    case.validate_response(response, excluded_checks=[schemathesis.checks.positive_data_acceptance])
