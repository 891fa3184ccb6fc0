"""GET /robots/{id}/collision-geometry: the shapes /collisions checks, for a viewer or a planner.

Checked against independent sources: the URDF's own `<collision>` elements read here with ElementTree (links,
kinds, sizes, origins), the textbook DH segments between consecutive /fk frames (capsules), the mesh files'
bytes and their vertices read here from the binary STL (hulls: every vertex inside every outward face, the
volume of scipy's qhull hull), and /collisions itself: the numpy reference distance between the shapes placed
from this route and /fk equals the service's to 1e-9 m.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import jsonschema
import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial import ConvexHull

from app.config import Settings
from app.main import create_app
from app.reference import collision as ref
from app.registry.catalog import catalog
from app.registry.visual import builtin_mesh

from .test_collisions import PRIMITIVES_URDF, collisions, link_poses, pose, rpy_matrix, world_shape


def geometry(client: TestClient, robot: str, **params: Any) -> dict[str, Any]:
    r = client.get(f"/robots/{robot}/collision-geometry", params=params)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def urdf_collisions(robot: str) -> list[tuple[str, str, list[float] | None, np.ndarray, str | None]]:
    """(link, kind, size, X_LS, mesh URI) of each <collision> of a built-in's URDF file, in document order."""
    out = []
    for link in ET.parse(catalog()[robot].path).getroot().iter("link"):
        for element in link.iter("collision"):
            origin = element.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            X = np.eye(4)
            X[:3, :3], X[:3, 3] = rpy_matrix(rpy), xyz
            g = next(iter(element.find("geometry")))  # type: ignore[arg-type]
            size = {
                "box": lambda g: [float(v) for v in g.get("size").split()],
                "sphere": lambda g: [float(g.get("radius"))],
                "cylinder": lambda g: [float(g.get("radius")), float(g.get("length"))],
                "mesh": lambda g: None,
            }[g.tag](g)
            out.append((link.get("name", ""), g.tag, size, X, g.get("filename")))
    return out


def stl_vertices(data: bytes) -> np.ndarray:
    """The distinct vertices of a binary STL file (80-byte header, a count, 50 bytes a triangle)."""
    count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    assert len(data) == 84 + 50 * count, "not a binary STL"
    rows = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]), count=count, offset=84)
    return np.unique(rows["v"].reshape(-1, 3).astype(float), axis=0)


def placed_shape(shape: dict[str, Any], X_WL: np.ndarray) -> ref.Shape:
    """The reference shape of a primitive this route describes, at its link's world pose X_WL."""
    size = shape["size"][0] if shape["kind"] == "sphere" else shape["size"]
    return world_shape(shape["kind"], X_WL @ np.array(shape["placement"]["matrix"]), size)


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_every_shape_is_the_urdfs_collision_element(client: TestClient, robot: str) -> None:
    answer = geometry(client, robot)
    expected = urdf_collisions(robot)
    assert answer["robot"] == robot and answer["collision"] == client.get(f"/robots/{robot}").json()["collision"]
    assert len(answer["shapes"]) == len(expected) == answer["collision"]["geometries"]
    for shape, (link, kind, size, X, uri) in zip(answer["shapes"], expected, strict=True):
        assert (shape["link"], shape["kind"]) == (link, kind)
        np.testing.assert_allclose(shape["placement"]["matrix"], X, atol=1e-12)
        if kind == "mesh":
            assert shape["size"] is None and shape["mesh"]["uri"] == uri and shape["mesh"]["scale"] == [1.0, 1.0, 1.0]
        else:
            assert shape["mesh"] is None
            np.testing.assert_allclose(shape["size"], size, rtol=1e-15)
        assert "hull" not in shape or shape["hull"] is None


def test_mesh_urls_serve_the_files_the_collision_model_reads(client: TestClient) -> None:
    for shape in geometry(client, "ur5")["shapes"]:
        if shape["kind"] != "mesh":
            continue
        url = shape["mesh"]["url"]
        assert url == "/robots/ur5/meshes/" + shape["mesh"]["uri"].removeprefix("package://")
        r = client.get(url)
        assert r.status_code == 200 and r.headers["content-type"] == "model/stl"
        assert r.content == builtin_mesh(shape["mesh"]["uri"]).read_bytes()  # type: ignore[union-attr]


def test_hulls_are_the_convex_hulls_of_the_mesh_vertices(client: TestClient) -> None:
    answer = geometry(client, "ur5", hulls="true")
    checked = 0
    for shape in answer["shapes"]:
        if shape["kind"] != "mesh":
            assert shape["hull"] is None
            continue
        mesh = stl_vertices(client.get(shape["mesh"]["url"]).content)
        V, F = np.array(shape["hull"]["vertices"]), np.array(shape["hull"]["faces"])
        assert V.shape[1] == 3 and F.shape[1] == 3 and F.min() >= 0 and F.max() < len(V)
        # each hull vertex is a vertex of the mesh
        gaps = np.min(np.linalg.norm(V[:, None, :] - mesh[None, :, :], axis=2), axis=1)
        assert gaps.max() < 1e-9
        # every mesh vertex lies inside every face, whose normals point outwards
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        outside = np.einsum("fi,vfi->vf", n, mesh[:, None, :] - a[None])
        assert outside.max() < 1e-9
        # its volume (divergence theorem over the outward triangles) is qhull's, computed here by scipy
        volume = np.einsum("fi,fi->f", a, np.cross(b, c)).sum() / 6.0
        assert volume == pytest.approx(ConvexHull(mesh).volume, rel=1e-9)
        checked += 1
    assert checked == 7


def test_primitive_shapes_placed_from_this_route_give_the_services_distances(client: TestClient) -> None:
    robot = client.post("/robots", json={"urdf": PRIMITIVES_URDF}).json()["id"]
    shapes = geometry(client, robot)["shapes"]
    assert [(s["link"], s["kind"], s["size"]) for s in shapes] == [
        ("base", "box", [0.4, 0.3, 0.1]),
        ("turret", "sphere", [0.08]),
        ("arm", "cylinder", [0.04, 0.5]),
    ]
    for q in ([0.0, 0.0], [0.7, -0.8], [-2.0, -1.0]):
        X = link_poses(client, robot, q, [s["link"] for s in shapes])
        placed = {s["link"]: placed_shape(s, X[s["link"]]) for s in shapes}
        answer = collisions(client, robot, q=q, distance=True)
        assert abs(answer["min_distance"] - ref.distance(placed["base"], placed["arm"]).distance) < 1e-9
        ball = {"shape": "sphere", "size": [0.05], "pose": {"translation": [0.3, 0.2, 0.5]}}  # sizes as this route gives them
        answer = collisions(client, robot, q=q, distance=True, self=False, obstacles=[ball])
        obstacle = ref.Sphere(pose([0.3, 0.2, 0.5]), 0.05)
        assert abs(answer["min_distance"] - min(ref.distance(s, obstacle).distance for s in placed.values())) < 1e-9


def test_dh_capsules_run_along_the_textbook_segments(client: TestClient) -> None:
    """puma560: each capsule's axis ends are o_{i-1} → o_{i-1} + d_i·z_{i-1} → o_i, radius 0.05 (zero-length: a ball)."""
    from tests.conftest import dh_table

    q = [0.3, -0.6, 0.9, 0.2, 0.5, -0.4]
    frames = ["base"] + [f"link{i}" for i in range(1, 7)]
    X = link_poses(client, "puma560", q, frames)
    expected = []
    for i, row in enumerate(dh_table("puma560")["links"], start=1):
        o_prev, z_prev, o_i = X[frames[i - 1]][:3, 3], X[frames[i - 1]][:3, 2], X[frames[i]][:3, 3]
        joint = o_prev + row.get("d", 0.0) * z_prev
        pieces = [(o_prev, joint)] if row.get("d", 0.0) else []
        if np.linalg.norm(o_i - joint) > 1e-12 or not pieces:
            pieces.append((joint, o_i))
        expected += [(f"link{i}", start, end) for start, end in pieces]
    shapes = geometry(client, "puma560")["shapes"]
    assert len(shapes) == len(expected)
    for shape, (link, start, end) in zip(shapes, expected, strict=True):
        radius, length = shape["size"]
        assert (shape["link"], shape["kind"], radius) == (link, "capsule", 0.05)
        W = X[link] @ np.array(shape["placement"]["matrix"])
        ends = [W[:3, :3] @ [0.0, 0.0, s * length / 2] + W[:3, 3] for s in (-1, 1)]
        assert min(np.linalg.norm(ends[0] - start) + np.linalg.norm(ends[1] - end), np.linalg.norm(ends[1] - start) + np.linalg.norm(ends[0] - end)) < 1e-9


def test_no_collision_geometry_answers_422_and_hulls_over_the_answer_limit_413(client: TestClient, tmp_path: Any) -> None:
    urdf = PRIMITIVES_URDF.replace("<collision>", "<visual>").replace("</collision>", "</visual>")
    robot = client.post("/robots", json={"urdf": urdf}).json()["id"]
    r = client.get(f"/robots/{robot}/collision-geometry")
    assert r.status_code == 422 and "no collision geometry" in r.json()["detail"]
    assert client.get("/robots/no-such-robot/collision-geometry").status_code == 404
    with TestClient(create_app(Settings(data_dir=tmp_path / "small", max_answer_bytes=2**16))) as small:
        assert small.get("/robots/ur5/collision-geometry").status_code == 200
        r = small.get("/robots/ur5/collision-geometry", params={"hulls": "true"})
        assert r.status_code == 413 and "KINSERVE_MAX_ANSWER_BYTES" in r.json()["detail"]


def test_the_route_is_documented_with_its_schema_and_examples(client: TestClient) -> None:
    document = client.get("/openapi.json").json()
    op = document["paths"]["/robots/{robot_id}/collision-geometry"]["get"]
    assert op["operationId"] == "collision_geometry" and op["tags"] == ["collisions"]
    hulls = next(p for p in op["parameters"] if p["name"] == "hulls")
    assert hulls["description"] and set(hulls["examples"]) == {"no", "yes"}
    schema = op["responses"]["200"]["content"]["application/json"]["schema"]
    assert schema["$ref"].endswith("/CollisionGeometryAnswer")
    shape = document["components"]["schemas"]["CollisionShapeOut"]["properties"]
    assert {"link", "kind", "placement", "size", "mesh", "hull"} <= set(shape) and all(p.get("description") for p in shape.values())
    for robot, params in (("ur5", {"hulls": "true"}), ("panda", {}), ("puma560", {})):  # every answer fits the schema
        jsonschema.validate(geometry(client, robot, **params), {**schema, "components": document["components"]})
