"""Audit of the service against the words of shared/API.md: one test per deviation found (each failed before its
fix), and the documented interpretation of each statement the contract leaves open.

Numbers come from the contract's own text (its tolerances and example message) or from an independent
computation in the test (finite differences of /fk poses, numpy on the answered Jacobian).
"""

from __future__ import annotations

from typing import Any

import jsonschema
import numpy as np
import pytest
from fastapi.testclient import TestClient

Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.5]  # UR5, away from singularities


def schema(client: TestClient) -> dict[str, Any]:
    return client.get("/openapi.json").json()


# ----------------------------------------------------------------------------- OpenAPI: every field described
def test_every_request_field_and_parameter_is_described(client: TestClient) -> None:
    """API.md: "The OpenAPI document … must describe every field below with units, shapes and an example".
    DHTable.name, DHTable.links and the upload form's `name` and `tip_frame` had no description."""
    document = schema(client)
    bare = [
        f"{name}.{field}"
        for name, component in document["components"]["schemas"].items()
        for field, prop in component.get("properties", {}).items()
        if not prop.get("description")
    ]
    bare += [
        f"{method.upper()} {path} {parameter['name']}"
        for path, operations in document["paths"].items()
        for method, operation in operations.items()
        for parameter in operation.get("parameters", [])
        if not parameter.get("description")
    ]
    assert bare == []


def test_every_field_has_an_example_that_fits_its_schema(client: TestClient) -> None:
    """API.md: "must describe every field below with units, shapes and an example". 325 properties of the served
    schemas had no example (the operations had named examples, the fields none); each one's example must be valid
    for the field's own schema (type, shape, enum), so a wrong example fails here."""
    components = schema(client)["components"]
    missing, invalid = [], []
    for name, component in components["schemas"].items():
        for field, prop in component.get("properties", {}).items():
            examples = prop.get("examples", [prop["example"]] if "example" in prop else [])
            if not examples:
                missing.append(f"{name}.{field}")
            for value in examples:
                try:
                    jsonschema.validate(value, {**{k: v for k, v in prop.items() if k != "examples"}, "components": components})
                except jsonschema.ValidationError as exc:
                    invalid.append(f"{name}.{field}: {exc.message[:120]}")
    assert missing == [] and invalid == []


# ----------------------------------------------------------------------------- errors name the actual value
def test_a_refused_quaternion_names_its_actual_norm(client: TestClient) -> None:
    """API.md: 422 for "a quaternion that is not unit length within 1e-6"; the message names what came. A norm of
    1 + 2e-6 was refused with "got norm 1" (six significant digits), the very value it accepts."""
    r = client.post("/robots/ur5/ik", json={"target": {"translation": [0.4, 0.1, 0.4], "quaternion": [0, 0, 0, 1 + 2e-6]}})
    assert r.status_code == 422
    assert "target.quaternion" in r.json()["detail"] and "1.000002" in r.json()["detail"]
    r = client.post("/transforms/twist", json={"pose": {"quaternion": [0, 0, 0, 1 + 2e-6]}, "twist": [0] * 6})
    assert r.status_code == 422 and "1.000002" in r.json()["detail"]
    within = client.post("/transforms/twist", json={"pose": {"quaternion": [0, 0, 0, 1 + 5e-7]}, "twist": [1, 0, 0, 0, 0, 0]})
    assert within.status_code == 200, within.text  # within 1e-6: accepted


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("/robots/ur5/fk", {"q": [0, 0, True, 0, 0, 0]}, "q.2"),
        ("/robots/ur5/fk", {"qs": [[0] * 6, [0, 0, 0, "x", 0, 0]]}, "qs.1.3"),
        ("/robots/ur5/conditioning", {"q": Q, "rows": ["vx", "vq"]}, "rows.1"),
        ("/robots", {"dh": {"name": "x", "links": [{"a": 0, "alpha": 0, "m": 1, "I": [1, 2]}]}}, "dh.links.0.I"),
        # checks across fields name the field to fix (they answered an empty `field`): the first alternative
        # when none was given, the second when both were
        ("/robots/ur5/fk", {}, "q"),
        ("/robots/ur5/jacobian", {"q": Q, "qs": [Q]}, "qs"),
        ("/robots/ur5/ik", {"random_seed": 3}, "target"),
        ("/robots", {}, "builtin"),
        ("/robots", {"builtin": "ur5", "dh": {"name": "x", "links": [{"a": 0, "alpha": 0}]}}, "dh"),
        ("/robots", {"builtin": "ur5", "tip_frame": "tool0"}, "tip_frame"),
    ],
)
def test_validation_errors_locate_the_field_as_a_request_path(client: TestClient, path: str, body: dict[str, Any], field: str) -> None:
    """API.md: "the message names the field and what was expected"; the served schema documents `field` as "a
    dotted path, e.g. 'q.3'". Fields typed as unions answered pydantic's branch tags ('q.list[float].2')."""
    r = client.post(path, json=body)
    assert r.status_code == 422
    items = r.json()["detail"]
    assert field in [item["field"] for item in items], items
    for item in items:
        assert "[" not in item["field"], item  # no 'list[float]', "literal['all']" tags
        assert item["field"] == ".".join(str(p) for p in item["loc"] if p != "body"), item


# ----------------------------------------------------------------------------- IK reasons (the solver: app/kinematics/ik.py)
def test_a_target_far_out_of_reach_says_so(client: TestClient) -> None:
    """API.md: "On failure `q` is the best configuration found and `reason` says why (iteration limit, target out
    of reach, joint limits…)". The UR5 reaches less than 1 m from its base (independent bound: the norm of the
    farthest tool0 position over random configurations), so a point 5 m away is out of reach, whatever the
    iteration budget."""
    rng = np.random.default_rng(0)
    qs = rng.uniform(-np.pi, np.pi, (200, 6)).tolist()
    poses = client.post("/robots/ur5/fk", json={"qs": qs}).json()["poses"]
    reach = max(float(np.linalg.norm(p["tool0"]["translation"])) for p in poses)
    assert reach < 1.2
    r = client.post("/robots/ur5/ik", json={"target": {"translation": [5.0, 0, 0]}, "axes": [True, True, True, False, False, False]})
    answer = r.json()
    assert r.status_code == 200 and answer["success"] is False
    assert answer["position_error"] >= 5.0 - reach
    assert answer["reason"].startswith("target out of reach"), answer["reason"]


# ----------------------------------------------------------------------------- what the contract leaves open, as documented
def fd_world_jacobian(client: TestClient, q: list[float], frame: str, h: float = 1e-6) -> np.ndarray:
    """⁰J of `frame`'s origin by central differences of /fk poses (angular rows from log(R₊R₋ᵀ)/2h)."""
    J = np.zeros((6, len(q)))
    for k in range(len(q)):
        qp, qm = list(q), list(q)
        qp[k] += h
        qm[k] -= h
        Tp, Tm = (np.array(client.post("/robots/ur5/fk", json={"q": x, "frames": [frame]}).json()["poses"][frame]["matrix"]) for x in (qp, qm))
        J[:3, k] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = Tp[:3, :3] @ Tm[:3, :3].T
        J[3:, k] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / 2 / (2 * h)
    return J


def test_expressed_in_rotates_the_world_result_and_is_refused_with_other_references(client: TestClient) -> None:
    """API.md: "Optional `expressed_in` … the result is diag(ᴬR_world, ᴬR_world) applied to the `world` result".
    It does not say what `expressed_in` means with `reference: local` or `spatial`: the service refuses the pair
    (422) and its OpenAPI description says so."""
    frame_A = "shoulder_link"
    T_WA = np.array(client.post("/robots/ur5/fk", json={"q": Q, "frames": [frame_A]}).json()["poses"][frame_A]["matrix"])
    R_AW = T_WA[:3, :3].T
    expected = np.block([[R_AW, np.zeros((3, 3))], [np.zeros((3, 3)), R_AW]]) @ fd_world_jacobian(client, Q, "tool0")
    r = client.post("/robots/ur5/jacobian", json={"q": Q, "expressed_in": frame_A})
    assert r.status_code == 200
    assert np.abs(np.array(r.json()["jacobian"]) - expected).max() < 1e-6
    for reference in ("local", "spatial"):
        refused = client.post("/robots/ur5/jacobian", json={"q": Q, "expressed_in": frame_A, "reference": reference})
        assert refused.status_code == 422 and "expressed_in" in refused.json()["detail"]
    described = schema(client)["components"]["schemas"]["JacobianRequest"]["properties"]["expressed_in"]["description"]
    assert "reference world only" in described and "422" in described


def test_analytical_rows_are_angle_rates_whatever_the_reference(client: TestClient) -> None:
    """API.md: `kind: analytical` maps "the angular rows to rates of the chosen orientation angles, J_A =
    diag(I, B(φ)⁻¹)·J, the angular rows becoming φ̇". With `reference: local`, B(φ)⁻¹ times J's local angular
    rows would not be φ̇; the service keeps the meaning (φ̇ of ᵂR_frame, checked by finite differences of the
    answered `angles`) and keeps the linear rows of the reference; its OpenAPI description says so."""
    h = 1e-6
    body = {"kind": "analytical", "orientation": "rpy", "reference": "local"}
    J = np.array(client.post("/robots/ur5/jacobian", json={"q": Q, **body}).json()["jacobian"])
    for k in range(6):
        qp, qm = list(Q), list(Q)
        qp[k] += h
        qm[k] -= h
        ap, am = (np.array(client.post("/robots/ur5/jacobian", json={"q": x, **body}).json()["angles"]) for x in (qp, qm))
        assert np.abs(J[3:, k] - (ap - am) / (2 * h)).max() < 1e-6
    local = np.array(client.post("/robots/ur5/jacobian", json={"q": Q, "reference": "local"}).json()["jacobian"])
    assert np.abs(J[:3] - local[:3]).max() < 1e-12
    described = schema(client)["components"]["schemas"]["JacobianRequest"]["properties"]["kind"]["description"]
    assert "whatever the `reference`" in described


def test_batches_list_the_computed_fields_and_keep_the_echoes_single(client: TestClient) -> None:
    """API.md: "with `qs` each result field becomes a list in the same order". The service reads "result field"
    as each computed, per-configuration field; the fields that echo the request (frame, reference, rows,
    joint_names) stay single, as the `qs` description says."""
    qs = [Q, [0.0, -1.2, 1.4, -0.3, 1.2, 0.5]]
    single = [client.post("/robots/ur5/jacobian", json={"q": q}).json() for q in qs]
    batch = client.post("/robots/ur5/jacobian", json={"qs": qs}).json()
    assert np.array(batch["jacobian"]).shape == (2, 6, 6)  # batch axis first
    for b in range(2):
        assert batch["jacobian"][b] == single[b]["jacobian"] and batch["pose"][b] == single[b]["pose"]
    assert batch["rows"] == ["vx", "vy", "vz", "wx", "wy", "wz"] and batch["frame"] == "tool0" and batch["reference"] == "world"
    assert batch["joint_names"] == single[0]["joint_names"]
    described = schema(client)["components"]["schemas"]["JacobianRequest"]["properties"]["qs"]["description"]
    assert "stay single" in described


def test_required_six_vectors_say_so_in_the_schema(client: TestClient) -> None:
    """API.md lists `wrench` of /torques, `qdot` of /velocity and `twist` of /inverse-velocity without `?`
    (required); the schema marks them optional because `wrenches`/`qdots`/`twists` may stand in for them, so each
    description says which one is required (and the service answers 422 without either)."""
    properties = {name: schema(client)["components"]["schemas"][name]["properties"] for name in ("TorquesRequest", "VelocityRequest", "InverseVelocityRequest")}
    for model, field, batch in (("TorquesRequest", "wrench", "wrenches"), ("VelocityRequest", "qdot", "qdots"), ("InverseVelocityRequest", "twist", "twists")):
        assert f"required: `{field}` or `{batch}`" in properties[model][field]["description"]
    for path, body in (("torques", {"gravity": True}), ("velocity", {}), ("inverse-velocity", {})):
        r = client.post(f"/robots/ur5/{path}", json={"q": Q, **body})
        assert r.status_code == 422 and "is required" in r.json()["detail"]


def test_random_seed_takes_any_integer(client: TestClient) -> None:
    """API.md: "`random_seed?` (integer; the same request with the same `random_seed` gives the same answer …)".
    A negative integer answered 422 (the schema took 0 … 2⁶³ − 1 only)."""
    body = {"target": {"translation": [0.3, 0.2, 0.5]}, "axes": [True, True, True, False, False, False], "max_iterations": 3}
    answers = [client.post("/robots/panda/ik", json={**body, "random_seed": seed}) for seed in (-7, -7, -(2**63), 2**63 - 1)]
    assert [r.status_code for r in answers] == [200] * 4, answers[0].text
    assert answers[0].json() == answers[1].json()
    assert client.post("/robots/panda/ik", json={**body, "random_seed": 2**63}).status_code == 422  # beyond 64 bits


def test_world_axes_of_a_dh_robot_with_a_base_pose_are_the_world_not_the_base(client: TestClient) -> None:
    """API.md: `world` is "velocity of the origin of `frame`, axes of the world (base) frame", and a DH table's
    `base` is a pose. With a base turned 90° about x the two differ: the service answers world axes (the frame
    /fk poses are given in, as Corke's jacob0 with robot.base), checked by finite differences of /fk."""
    table = {
        "name": "turned",
        "convention": "standard",
        "links": [{"a": 0.4, "alpha": 0.3}, {"a": 0.3, "alpha": 0, "d": 0.1}],
        "base": {"translation": [0.1, 0, 0.2], "rpy": [np.pi / 2, 0, 0]},
    }
    robot = client.post("/robots", json={"dh": table}).json()["id"]
    q, h = [0.4, -0.7], 1e-6
    J = np.array(client.post(f"/robots/{robot}/jacobian", json={"q": q}).json()["jacobian"])
    for k in range(2):
        qp, qm = list(q), list(q)
        qp[k] += h
        qm[k] -= h
        pp, pm = (np.array(client.post(f"/robots/{robot}/fk", json={"q": x}).json()["poses"]["tool"]["translation"]) for x in (qp, qm))
        assert np.abs(J[:3, k] - (pp - pm) / (2 * h)).max() < 1e-6
    assert np.abs(J[3:, 0] - [0, -1, 0]).max() < 1e-12  # joint 1 turns about the base's z, world −y
    described = schema(client)["components"]["schemas"]["JacobianRequest"]["properties"]["reference"]["description"]
    assert "`base` pose is given in" in described
