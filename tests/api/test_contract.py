"""Every compute answer fits the response schema the service serves in /openapi.json.

Each endpoint is called with `q` and with `qs`, with every `reference`, `kind`, `orientation`, `method` and
`rows` option, and every dynamics endpoint with and without rates, wrenches, payloads and gravity vectors, on a
1-DoF DH robot with inertial data, a 6-DoF arm (UR5), a continuous-joint arm (Kinova) and a mimic-joint arm
(Panda). A single answer must fit the single form of the documented response, a batch answer its batch form;
the schemas forbid undocumented fields, so a field the documentation lacks fails here too.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import jsonschema
import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

ONE_DOF = {
    "name": "one",
    "convention": "standard",
    "links": [{"a": 0.5, "alpha": 0.3, "m": 1.0, "r": [-0.25, 0, 0], "I": [0.001, 0.02, 0.02, 0, 0, 0]}],
    "tool": {"translation": [0, 0, 0.1]},
}


@pytest.fixture(scope="module")
def api(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, dict[str, Any], dict[str, str]]]:
    with TestClient(create_app(Settings(data_dir=tmp_path_factory.mktemp("contract")))) as c:
        one = c.post("/robots", json={"dh": ONE_DOF}).json()["id"]
        robots = {"one": one, "ur5": "ur5", "kinova": "kinova", "panda": "panda"}
        yield c, c.get("/openapi.json").json(), robots


def configurations(client: TestClient, robot_id: str) -> tuple[list[float], list[list[float]], dict[str, Any]]:
    summary = client.get(f"/robots/{robot_id}").json()
    n = summary["dof"]
    q = [0.1 + 0.13 * k for k in range(n)]
    qs = [q, [0.4 - 0.07 * k for k in range(n)], [-0.3 + 0.05 * k for k in range(n)]]
    return q, qs, summary


def bodies(summary: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    n, frames, tip = summary["dof"], summary["frames"], summary["tip_frame"]
    other = frames[len(frames) // 2]
    out: list[tuple[str, dict[str, Any]]] = [("fk", {}), ("fk", {"frames": [tip, other]}), ("fk", {"frames": "all"})]
    for reference in ("world", "local", "spatial"):
        out += [
            ("jacobian", {"reference": reference}),
            ("jacobian", {"reference": reference, "point": [0, 0, 0.1], "qdot": [0.2] * n}),
            ("jacobian", {"reference": reference, "include_pose": False}),
            ("velocity", {"reference": reference, "qdot": [0.1] * n}),
            ("torques", {"reference": reference, "wrench": [0, 0, 10, 0, 0, 0], "joint_wrenches": True}),
            ("conditioning", {"reference": reference}),
        ]
    for orientation in ("rpy", "rpy_xyz", "euler_zyz"):
        out += [
            ("jacobian", {"kind": "analytical", "orientation": orientation}),
            ("jacobian", {"kind": "analytical", "orientation": orientation, "qdot": [0.1] * n}),
        ]
    out += [
        ("jacobian", {"expressed_in": other}),
        ("inverse-velocity", {"twist": [0.01, 0, 0, 0, 0, 0.1]}),
        ("inverse-velocity", {"twist": [0.01, 0, 0, 0, 0, 0.1], "method": "dls", "damping": 0.05}),
        ("inverse-velocity", {"twist": [0.01, 0, 0, 0, 0, 0.1], "axes": [True, True, False, False, False, True], "qdot_null": [0.1] * n}),
        ("torques", {"wrench": [1, 0, 0, 0, 0, 0], "gravity": summary["has_inertia"]}),
        ("conditioning", {"rows": "translation", "gradient": False}),
        ("conditioning", {"rows": "rotation"}),
        ("conditioning", {"rows": ["vx", "vy", "wz"]}),
        ("transforms/twist", {"from_frame": other, "to_frame": tip, "twist": [1, 0, 0, 0, 0, 1]}),
        ("transforms/wrench", {"from_frame": tip, "to_frame": other, "wrench": [1, 0, 0, 0, 0, 1], "mode": "rotate"}),
    ]
    return out + (dynamics_bodies(summary) if summary["has_inertia"] else [])


def dynamics_bodies(summary: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    n, frames = summary["dof"], summary["frames"]
    payload = {"mass": 1.5, "com": [0, 0, 0.05], "inertia": [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.02]]}
    moving = {"qdot": [0.1] * n, "wrench": [1, 0, 2, 0, 0.1, 0], "payload": payload, "gravity_vector": [0, 1, -9]}
    return [
        ("inverse-dynamics", {}),
        ("inverse-dynamics", {**moving, "qddot": [0.2] * n, "reference": "local", "point": [0, 0, 0.1]}),
        ("mass-matrix", {}),
        ("mass-matrix", {"payload": {"mass": 1.0, "frame": frames[len(frames) // 2]}}),
        ("dynamics-terms", {}),
        ("dynamics-terms", {"qdot": [0.1] * n, "payload": payload, "gravity_vector": [0, 0, -1.62]}),
        ("forward-dynamics", {"tau": [0.5] * n}),
        ("forward-dynamics", {**moving, "tau": [0.5] * n, "reference": "spatial"}),
        ("torques", {"wrench": [0] * 6, "gravity": True, "payload": payload, "gravity_vector": [0, 0, -9.81]}),
    ]


def response_schemas(document: dict[str, Any], path: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(single, batch) schemas of a compute operation's 200 answer, resolvable against the document."""
    schema = document["paths"][path]["post"]["responses"]["200"]["content"]["application/json"]["schema"]
    refs = [s["$ref"] for s in schema["oneOf"]]
    assert schema["discriminator"]["propertyName"] == "form", schema
    assert len(refs) == 2 and refs[1] == refs[0] + "Batch", refs
    components = document["components"]
    return ({"$ref": refs[0], "components": components}, {"$ref": refs[1], "components": components})


def representation_singularity(robot: str, body: dict[str, Any], answer: Any) -> bool:
    """A planar 1-DoF arm is always at ϑ = 0 in ZYZ angles: the contract's 422, not a schema failure."""
    return robot == "one" and body.get("orientation") == "euler_zyz" and "representation singularity" in str(answer)


@pytest.mark.parametrize("robot", ["one", "ur5", "kinova", "panda"])
def test_every_answer_fits_the_served_schema(api: tuple[TestClient, dict[str, Any], dict[str, str]], robot: str) -> None:
    client, document, robots = api
    robot_id = robots[robot]
    q, qs, summary = configurations(client, robot_id)
    checked = 0
    for endpoint, body in bodies(summary):
        single, batch = response_schemas(document, f"/robots/{{robot_id}}/{endpoint}")
        for key, value, schema in (("q", q, single), ("qs", qs, batch)):
            r = client.post(f"/robots/{robot_id}/{endpoint}", json={key: value, **body})
            if r.status_code == 422 and representation_singularity(robot, body, r.json()):
                continue
            assert r.status_code == 200, (endpoint, key, body, r.text)
            try:
                jsonschema.validate(r.json(), schema)
            except jsonschema.ValidationError as exc:
                raise AssertionError(f"{robot} {endpoint} {key} {body}: {exc.message} at {list(exc.absolute_path)}") from None
            checked += 1
    assert checked >= 2 * len(bodies(summary)) - 4


@pytest.mark.parametrize("kind", ["twist", "wrench"])
def test_frame_transform_answers_fit_the_served_schema(api: tuple[TestClient, dict[str, Any], dict[str, str]], kind: str) -> None:
    client, document, _ = api
    schema = document["paths"][f"/transforms/{kind}"]["post"]["responses"]["200"]["content"]["application/json"]["schema"]
    for mode in ("rigid", "rotate"):
        r = client.post(f"/transforms/{kind}", json={"pose": {"translation": [1, 2, 3], "rpy": [0.1, 0.2, 0.3]}, kind: [1, 2, 3, 4, 5, 6], "mode": mode})
        assert r.status_code == 200, r.text
        jsonschema.validate(r.json(), {**schema, "components": document["components"]})


def test_schemas_forbid_undocumented_fields(api: tuple[TestClient, dict[str, Any], dict[str, str]]) -> None:
    """The check above has teeth: an answer with one extra field does not fit."""
    client, document, _ = api
    single, _ = response_schemas(document, "/robots/{robot_id}/jacobian")
    answer = client.post("/robots/ur5/jacobian", json={"q": [0] * 6}).json()
    jsonschema.validate(answer, single)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**answer, "surprise": 1}, single)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**answer, "jacobian": [answer["jacobian"]]}, single)
