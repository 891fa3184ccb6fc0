"""A client generated from the served OpenAPI document (``openapi-python-client``) understands every compute
answer: the single and the batch form are told apart by ``form`` (the document's discriminator), and the parsed
answer says what the plain JSON says.

The generator runs on the document the service serves; the generated package talks to the app through
Starlette's test client (an ``httpx.Client``), one request per body of :mod:`.answers` (single, batch and the
variants that fill the optional fields; ``test_typescript_types`` checks the same answers against TypeScript types).
"""

from __future__ import annotations

import importlib
import json
import shutil
import subprocess
import sys
import typing
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

from .answers import COMPUTE_OPS, ROBOT, answers, is_batch, write_document

MODULES = {  # op → the generated module (its tag's folder and the operation id)
    "fk": "kinematics.fk",
    "jacobian": "kinematics.jacobian",
    "velocity": "kinematics.velocity",
    "inverse-velocity": "kinematics.inverse_velocity",
    "torques": "kinematics.torques",
    "conditioning": "kinematics.conditioning",
    "ik": "kinematics.ik",
    "inverse-dynamics": "dynamics.inverse_dynamics",
    "mass-matrix": "dynamics.mass_matrix",
    "dynamics-terms": "dynamics.dynamics_terms",
    "forward-dynamics": "dynamics.forward_dynamics",
    "collisions": "collisions.collisions",
}


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ModuleType, TestClient]]:
    generator = shutil.which("openapi-python-client") or str(Path(sys.executable).parent / "openapi-python-client")
    folder = tmp_path_factory.mktemp("generated")
    with TestClient(create_app(Settings(data_dir=folder / "data"))) as client:
        document = write_document(client, folder)
        done = subprocess.run(
            [generator, "generate", "--path", str(document), "--meta", "none", "--output-path", str(folder / "kinserve_api")],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 0, done.stdout + done.stderr
        sys.path.insert(0, str(folder))
        try:
            yield importlib.import_module("kinserve_api"), client
        finally:
            sys.path.remove(str(folder))
            for name in [m for m in sys.modules if m == "kinserve_api" or m.startswith("kinserve_api.")]:
                del sys.modules[name]


def plain(value: Any) -> Any:
    """JSON as the generated models' to_dict writes it back (the same values; floats as parsed)."""
    return json.loads(json.dumps(value))


def test_every_compute_route_has_its_generated_module() -> None:
    assert sorted(MODULES) == COMPUTE_OPS


@pytest.mark.parametrize("op", sorted(MODULES))
def test_a_generated_client_parses_single_and_batch_answers_of_every_compute_route(generated: tuple[ModuleType, TestClient], op: str) -> None:
    package, http = generated
    api = importlib.import_module(f"kinserve_api.api.{MODULES[op]}")
    client = package.Client(base_url="http://testserver")
    client.set_httpx_client(http)
    request_model = typing.get_type_hints(api.sync)["body"]
    for body, expected in answers(http, op):
        batched = is_batch(body)
        answer = api.sync(robot_id=ROBOT, client=client, body=request_model.from_dict(body))
        assert type(answer).__name__.endswith("AnswerBatch" if batched else "Answer"), (op, type(answer).__name__)
        assert answer.form == ("batch" if batched else "single")
        assert plain(answer.to_dict()) == expected, op
