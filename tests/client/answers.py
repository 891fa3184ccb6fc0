"""Real answers of every compute route, single and batch, for the tests of clients generated from the served
OpenAPI document (``test_generated_client``: openapi-python-client; ``test_typescript_types``: openapi-typescript
and tsc): the bodies are the stream test's, one single (`q`, `target`) and one batch (`qs`, `targets`) per route,
and :data:`VARIANTS`, which fill the fields those leave null or out, posted for the built-in ur5."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from ..api.test_stream import BODIES, QS, Q  # one body per compute op, single and batch (ur5)

ROBOT = "ur5"
COMPUTE_OPS = sorted(BODIES)
SINGULAR = [0.0] * 6  # the ur5 stretched out: rank 5, no condition number
FAR = {"translation": [5.0, 0.0, 0.0]}  # out of the ur5's reach: an IK answer with a reason
# Answers with the optional and nullable fields filled in: the analytical Jacobian with dJ/dt, per-joint
# wrenches, a singular configuration, a failed and a collision-checked IK, distances in a batch.
VARIANTS: dict[str, list[dict[str, Any]]] = {
    "fk": [{"q": Q, "frames": ["tool0", "base_link"]}],
    "jacobian": [
        {"q": Q, "kind": "analytical", "orientation": "rpy", "expressed_in": "base_link", "point": [0, 0, 0.1], "qdot": [0.1] * 6},
        {"qs": QS, "kind": "analytical", "orientation": "euler_zyz", "qdots": [[0.1] * 6] * 3, "reference": "local"},
    ],
    "velocity": [{"q": Q, "qdot": [0.1] * 6, "expressed_in": "base_link"}],
    "torques": [
        {"q": Q, "wrench": [0, 0, 10, 0, 0, 0], "joint_wrenches": True},
        {"qs": QS, "wrenches": [[1, 0, 0, 0, 0, 0]] * 3, "joint_wrenches": True, "gravity": True},
    ],
    "conditioning": [{"q": SINGULAR}, {"qs": [SINGULAR, Q], "gradient": False}],
    "ik": [
        {"target": FAR, "restarts": 0, "max_iterations": 20},
        {"targets": [FAR, {"translation": [0.3, 0.2, 0.4]}], "avoid_collisions": True, "restarts": 0, "max_iterations": 50},
    ],
    "collisions": [{"q": Q}, {"qs": QS, "distance": True}],
}


def route(op: str) -> str:
    """The op's path as the OpenAPI document names it."""
    return f"/robots/{{robot_id}}/{op}"


def is_batch(body: dict[str, Any]) -> bool:
    return "qs" in body or "targets" in body


def write_document(client: TestClient, folder: Path) -> Path:
    """The OpenAPI document the app serves, as served, in ``folder/openapi.json``."""
    answer = client.get("/openapi.json")
    assert answer.status_code == 200, answer.text
    path = folder / "openapi.json"
    path.write_text(answer.text)
    return path


def answers(client: TestClient, op: str) -> list[tuple[dict[str, Any], Any]]:
    """``(body, its JSON answer)`` for the op's single and batch body and its variants, each answered 200."""
    found = []
    for body in [*BODIES[op], *VARIANTS.get(op, [])]:
        answer = client.post(f"/robots/{ROBOT}/{op}", json=body)
        assert answer.status_code == 200, (op, body, answer.text)
        found.append((body, answer.json()))
    return found
