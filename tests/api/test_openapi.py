"""The OpenAPI document teaches: every operation is described, its examples work, its answers are documented.

Walks the document the service serves (`/openapi.json`): operations (summary, description, a short unique
operationId, one tag, only the error statuses they can answer, each with the {"detail"} schema), every
response component's properties (a description each), and every named request example, which is sent to the
app as Swagger UI's "Try it out" would send it (path parameters from their examples) and must answer 2xx.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api.requests.examples import COMPUTE, ONE_LINK_URDF
from app.config import Settings
from app.main import create_app

ROOT = Path(__file__).resolve().parents[2]
OPERATION_IDS = {
    "health",
    "catalog",
    "list_robots",
    "load_robot",
    "upload_robot",
    "get_robot",
    "delete_robot",
    "robot_urdf",
    "robot_mesh",
    "fk",
    "jacobian",
    "velocity",
    "inverse_velocity",
    "torques",
    "conditioning",
    "robot_transform_twist",
    "robot_transform_wrench",
    "transform_twist",
    "transform_wrench",
}


@pytest.fixture(scope="module")
def api(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, dict[str, Any]]]:
    with TestClient(create_app(Settings(data_dir=tmp_path_factory.mktemp("openapi")))) as c:
        yield c, c.get("/openapi.json").json()


def operations(document: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for path, item in document["paths"].items():
        for method, operation in item.items():
            yield path, method, operation


def resolve(document: dict[str, Any], ref: str) -> dict[str, Any]:
    node: Any = document
    for part in ref.removeprefix("#/").split("/"):
        node = node[part]
    return node  # type: ignore[no-any-return]


def refs(node: Any) -> Iterator[str]:
    if isinstance(node, dict):
        if isinstance(node.get("$ref"), str):
            yield node["$ref"]
        for value in node.values():
            yield from refs(value)
    elif isinstance(node, list):
        for value in node:
            yield from refs(value)


def response_components(document: dict[str, Any]) -> set[str]:
    """Every schema component an operation's responses reach, directly or through other components."""
    todo = [r for _, _, op in operations(document) for r in refs(op["responses"])]
    seen: set[str] = set()
    while todo:
        ref = todo.pop()
        if ref not in seen:
            seen.add(ref)
            todo.extend(refs(resolve(document, ref)))
    return seen


def test_every_operation_is_described_once_with_a_short_id_and_one_tag(api: tuple[TestClient, dict[str, Any]]) -> None:
    _, document = api
    ids = []
    for path, method, op in operations(document):
        where = f"{method.upper()} {path}"
        assert op.get("summary"), where
        assert len(op.get("description", "")) > 80, where
        assert len(op.get("tags", [])) == 1, where  # listed once in Swagger UI and ReDoc
        ids.append(op["operationId"])
    assert len(ids) == len(set(ids)), ids
    assert OPERATION_IDS <= set(ids), OPERATION_IDS - set(ids)
    assert all(i.isidentifier() and len(i) <= 24 for i in ids), ids
    tags = {t["name"]: t["description"] for t in document["tags"]}
    assert {tag for _, _, op in operations(document) for tag in op["tags"]} <= set(tags)
    assert all(len(d) > 40 for d in tags.values()), tags
    info = document["info"]
    assert info["version"] and info["contact"]["name"] and info["license"]["identifier"] == "BSD-3-Clause"


def test_descriptions_name_pinocchio_and_the_toolbox(api: tuple[TestClient, dict[str, Any]]) -> None:
    _, document = api
    for path, method, op in operations(document):
        if op["tags"] == ["kinematics"] or op["tags"] == ["transforms"]:
            assert "Pinocchio" in op["description"], (method, path)
    jacobian = document["paths"]["/robots/{robot_id}/jacobian"]["post"]["description"]
    for word in ("jacob0", "jacobe", "LOCAL_WORLD_ALIGNED", "getFrameJacobian", "B(φ)⁻¹", "m/s", "rad/s"):
        assert word in jacobian, word


def test_every_response_property_has_a_description(api: tuple[TestClient, dict[str, Any]]) -> None:
    _, document = api
    components = response_components(document)
    assert "#/components/schemas/ConditioningAnswerBatch" in components and "#/components/schemas/ErrorOut" in components
    missing = [
        f"{ref.rsplit('/', 1)[1]}.{name}"
        for ref in sorted(components)
        for name, prop in resolve(document, ref).get("properties", {}).items()
        if not prop.get("description", "").strip()
    ]
    assert not missing, missing
    checked = sum(len(resolve(document, ref).get("properties", {})) for ref in components)
    assert checked > 120, checked  # the walk reached the answers' nested models (poses, joints, ellipsoids)


def test_each_operation_lists_only_errors_it_can_answer_with_the_detail_schema(api: tuple[TestClient, dict[str, Any]]) -> None:
    _, document = api
    for path, method, op in operations(document):
        for status, answer in op["responses"].items():
            if int(status) >= 400:
                schema = answer["content"]["application/json"]["schema"]
                assert schema == {"$ref": "#/components/schemas/ErrorOut"}, (method, path, status)
    errors = {(m, p): {int(s) for s in op["responses"] if int(s) >= 400} for p, m, op in operations(document)}
    assert errors[("get", "/health")] == set()
    assert errors[("get", "/robots/catalog")] == {401}
    assert errors[("post", "/transforms/twist")] == {400, 401, 413, 422}  # no robot: no 404, no store; 400: not UTF-8
    assert errors[("post", "/robots/{robot_id}/jacobian")] == {401, 404, 413, 422, 503}
    assert 406 in errors[("post", "/robots/{robot_id}/conditioning")]  # the one JSON-only compute answer
    assert {409, 507} <= errors[("post", "/robots")] and 409 not in errors[("post", "/robots/{robot_id}/fk")]
    assert "HTTPValidationError" not in document["components"]["schemas"]  # FastAPI's generic 422, replaced


def example_values(op: dict[str, Any]) -> dict[str, Any]:
    content = op.get("requestBody", {}).get("content", {}).get("application/json", {})
    return {name: ex["value"] for name, ex in content.get("examples", {}).items()}


def test_every_documented_example_answers_2xx(api: tuple[TestClient, dict[str, Any]]) -> None:
    client, document = api
    sent = 0
    for path, method, op in operations(document):
        url = path
        for parameter in op.get("parameters", []):
            if parameter["in"] == "path" and "examples" in parameter:
                first = next(iter(parameter["examples"].values()))["value"]
                url = url.replace("{" + parameter["name"] + "}", first)
        for name, value in example_values(op).items():
            assert "{" not in url, (path, "a path parameter without an example")
            r = client.request(method, url, json=value)
            assert 200 <= r.status_code < 300, (method, url, name, r.text)
            sent += 1
    assert sent >= 35
    for operation in COMPUTE:  # every compute operation has several named examples, a batch among them
        op = next(o for _, _, o in operations(document) if o["operationId"] == operation)
        values = example_values(op)
        assert len(values) >= 2 and any("qs" in v for v in values.values()), operation


def test_examples_mean_what_they_say(api: tuple[TestClient, dict[str, Any]]) -> None:
    """The jacobian examples' answers agree with each other: local = blockdiag(Rᵀ, Rᵀ)·world, analytical rows
    1–3 = geometric rows 1–3, and the wrist-singularity conditioning example is singular."""
    client, document = api
    op = document["paths"]["/robots/{robot_id}/jacobian"]["post"]
    values = example_values(op)
    world = client.post("/robots/ur5/jacobian", json=values["world"]).json()
    local = client.post("/robots/ur5/jacobian", json={**values["local_point"], "point": None}).json()
    R = np.array(world["pose"]["rotation"])
    J = np.array(world["jacobian"])
    np.testing.assert_allclose(np.array(local["jacobian"]), np.vstack([R.T @ J[:3], R.T @ J[3:]]), atol=1e-12)
    analytical = client.post("/robots/ur5/jacobian", json=values["analytical"]).json()
    np.testing.assert_allclose(np.array(analytical["jacobian"])[:3], J[:3], atol=1e-12)
    conditioning = example_values(document["paths"]["/robots/{robot_id}/conditioning"]["post"])
    assert client.post("/robots/ur5/conditioning", json=conditioning["wrist_singularity"]).json()["is_singular"] is True
    assert client.post("/robots/ur5/conditioning", json=conditioning["single"]).json()["is_singular"] is False


def test_docs_pages_load_only_packaged_assets(api: tuple[TestClient, dict[str, Any]]) -> None:
    client, _ = api
    for path, asset in (("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")):
        r = client.get(path)
        assert r.status_code == 200 and asset in r.text
        assert "http://" not in r.text and "https://" not in r.text and "<script>" not in r.text  # no CDN, no inline script
        assert "script-src 'self';" in r.headers["content-security-policy"]
        for src in [part.split('"')[1] for part in r.text.split("src=")[1:]] + [p.split('"')[1] for p in r.text.split("href=")[1:]]:
            assert client.get(src).status_code == 200, src
    assert "style-src 'self';" in client.get("/docs").headers["content-security-policy"]
    versions = (ROOT / "app/web/vendor/VERSIONS").read_text()
    assert "swagger-ui-dist 5.35.0" in versions and "redoc 2.5.2" in versions
    for licence in ("app/web/vendor/swagger-ui/LICENSE", "app/web/vendor/redoc/LICENSE"):
        assert (ROOT / licence).stat().st_size > 500


def test_the_example_urdf_uploads_and_the_inline_one_loads(api: tuple[TestClient, dict[str, Any]]) -> None:
    client, _ = api
    path = ROOT / "robots/examples/two_link.urdf"
    with path.open("rb") as f:
        r = client.post("/robots/upload", files={"file": ("two_link.urdf", f, "application/xml")}, data={"tip_frame": "tool"})
    assert r.status_code in (200, 201), r.text
    robot = r.json()
    assert robot["dof"] == 2 and robot["tip_frame"] == "tool" and robot["has_inertia"]
    # planar 0.4 m + 0.3 m links about z: at q = 0 the tool is at x = 0.7, z = 0.1 and J's vy row is [0.7, 0.3]
    answer = client.post(f"/robots/{robot['id']}/jacobian", json={"q": [0, 0]}).json()
    np.testing.assert_allclose(answer["pose"]["translation"], [0.7, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(answer["jacobian"][1], [0.7, 0.3], atol=1e-12)
    assert client.post("/robots", json={"urdf": ONE_LINK_URDF}).status_code in (200, 201)


def test_the_document_is_rendered_once_per_mount_point(settings: Settings, monkeypatch: pytest.MonkeyPatch) -> None:
    """/openapi.json is encoded once (FastAPI's route encoded it for every request, ≈ 5 ms of the event loop);
    under a proxy's root_path it names that mount point in `servers`, as FastAPI's route does."""
    app = create_app(settings)
    with TestClient(app) as client, TestClient(app, root_path="/kinserve") as mounted:
        first = client.get("/openapi.json")
        assert first.status_code == 200 and first.headers["content-type"] == "application/json"
        under = mounted.get("/openapi.json").json()
        monkeypatch.setattr(app, "openapi", lambda: pytest.fail("the document was built again"))
        again = client.get("/openapi.json")
        assert again.content == first.content and "servers" not in first.json()
        assert under["servers"] == [{"url": "/kinserve"}] and under["paths"] == first.json()["paths"]
        assert mounted.get("/openapi.json").json() == under
        assert client.head("/openapi.json").status_code == 200


@pytest.mark.parametrize("path", ["/robots", "/robots/upload"])
def test_the_200_answer_of_loading_an_already_loaded_robot_is_documented(client: TestClient, path: str) -> None:
    """POST /robots and /robots/upload answer 200 with a robot summary when the robot was already loaded (API.md):
    the served document gives that 200 the RobotSummary schema on both (schemathesis' status-code and
    response-schema checks flag an undocumented or schema-less one)."""
    urdf = (
        "<robot name='a'><link name='l'/><link name='m'/><joint name='j' type='revolute'><axis xyz='1 0 0'/>"
        "<limit lower='-1' upper='1' effort='1' velocity='1'/><parent link='l'/><child link='m'/></joint></robot>"
    )
    send = (
        (lambda: client.post(path, json={"urdf": urdf}))
        if path == "/robots"
        else (lambda: client.post(path, files={"file": ("a.urdf", urdf.encode())}))
    )
    assert send().status_code == 201
    assert send().status_code == 200
    responses = client.get("/openapi.json").json()["paths"][path]["post"]["responses"]
    assert "200" in responses
    schema = responses["200"].get("content", {}).get("application/json", {}).get("schema", {})
    assert schema.get("$ref", "").endswith("/RobotSummary"), responses["200"]


# ----------------------------------------------------------------------------- answer field examples
Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
QDOT = [0.1, 0.0, 0.0, 0.0, 0.0, 0.2]
POSE = {"translation": [0.1, 0.2, 0.3], "rpy": [0.0, 0.0, 1.5708]}
TOOL_TO_BASE = {"q": Q, "from_frame": "tool0", "to_frame": "base_link"}
ANSWERED_BY = [  # (answer schema, the request its field examples answer, its fields that request answers)
    ("FKAnswer", "/robots/ur5/fk", {"q": Q}, None),
    ("JacobianAnswer", "/robots/ur5/jacobian", {"q": Q, "qdot": QDOT}, ("jacobian", "jacobian_dot")),
    ("VelocityAnswer", "/robots/ur5/velocity", {"q": Q, "qdot": QDOT}, None),
    ("InverseVelocityAnswer", "/robots/ur5/inverse-velocity", {"q": Q, "twist": [0, 0, 0.1, 0, 0, 0]}, ("qdot", "achieved_twist", "residual")),
    # a sphere 12 cm above the forearm's frame, inside a 10 cm collision margin (the UR5 has no null space: not pushed)
    ("InverseVelocityAnswer", "/robots/ur5/inverse-velocity", {"q": Q, "twist": [0, 0, 0.1, 0, 0, 0], "collision_margin": 0.1, "obstacles": [
        {"shape": "sphere", "size": 0.05, "pose": {"translation": [0.2269, 0.039, 0.5668]}}]}, ("nearest",)),
    ("TorquesAnswer", "/robots/ur5/torques", {"q": Q, "wrench": [0, 20, 0, 0, 0, 0], "joint_wrenches": True}, None),
    ("ConditioningAnswer", "/robots/ur5/conditioning", {"q": Q}, None),
    ("InverseDynamicsAnswer", "/robots/ur5/inverse-dynamics", {"q": Q}, None),
    ("MassMatrixAnswer", "/robots/ur5/mass-matrix", {"q": Q}, None),
    ("DynamicsTermsAnswer", "/robots/ur5/dynamics-terms", {"q": Q, "qdot": QDOT}, None),
    ("ForwardDynamicsAnswer", "/robots/ur5/forward-dynamics", {"q": Q, "tau": [0] * 6}, None),
    ("RobotTransformAnswer", "/robots/ur5/transforms/twist", {**TOOL_TO_BASE, "twist": [0, 0, 0.1, 0, 0, 0]}, ("twist", "matrix")),
    ("RobotTransformAnswer", "/robots/ur5/transforms/wrench", {**TOOL_TO_BASE, "wrench": [0, 20, 0, 0, 0, 0]}, ("wrench",)),
    ("TransformAnswer", "/transforms/twist", {"pose": POSE, "twist": [0.1, 0, 0, 0, 0, 1]}, ("twist", "matrix")),
    ("TransformAnswer", "/transforms/wrench", {"pose": POSE, "wrench": [0, 0, -9.81, 0, 0, 0]}, ("wrench",)),
]


def _numbers(value: object) -> list[float]:
    """The numbers of a JSON value in document order (dict values by key), for comparing examples with answers."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, dict):
        return [x for k in sorted(value) for x in _numbers(value[k])]
    assert isinstance(value, list)
    return [x for v in value for x in _numbers(v)]


@pytest.mark.parametrize(("schema_name", "path", "body", "fields"), ANSWERED_BY, ids=[f"{a[0]}:{a[1]}" for a in ANSWERED_BY])
def test_answer_field_examples_are_the_ur5_answers_they_claim(
    api: tuple[TestClient, dict[str, Any]], schema_name: str, path: str, body: dict[str, Any], fields: tuple[str, ...] | None
) -> None:
    """app/api/openapi/field_examples.py says its values "are those of the built-in UR5 at q = [0.1, −1.0, 1.0, 0.2, 0.3,
    0.0] rad (rounded)": each answer field's example is the answer (to its 4 printed decimals) of the request it
    documents, not the request field of the same name (InverseDynamicsAnswer.tau is not /torques' Jᵀ·F,
    InverseVelocityAnswer.qdot not the request's joint rates, VelocityAnswer.twist and RobotTransformAnswer.twist/
    wrench not the request's vectors), and the ellipsoid, joint_wrenches and RobotTransformAnswer.matrix are the
    whole answer (6 radii and their axes, one row per joint, the adjoint of the frames' pose)."""
    client, document = api
    properties = document["components"]["schemas"][schema_name]["properties"]
    answer = client.post(path, json=body)
    assert answer.status_code == 200, answer.text
    got = answer.json()
    wrong = []
    for field in fields or tuple(properties):
        example = properties[field]["examples"][0]
        expected, actual = _numbers(example), _numbers(got[field])
        if expected and (len(expected) != len(actual) or not np.allclose(expected, actual, rtol=1e-3, atol=1e-3)):
            wrong.append(f"{field}: example {str(example)[:80]}, answer {str(got[field])[:80]}")
    assert wrong == []
