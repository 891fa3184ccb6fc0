"""POST /robots/{id}/collisions: self-collision and obstacles, distances, margins, allowed pairs.

Numbers are checked against the numpy reference (:mod:`app.reference.collision`), the shapes placed from the
service's own /fk link poses and the URDF's `<collision>` origins (or, for a DH table, the textbook segments
between consecutive DH frames): distances to 1e-9 m, flags exactly, witness points on the shapes' surfaces.
Mesh robots (panda) are checked on configurations known to collide and to be free.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.reference import collision as ref

# A base box, a shoulder sphere on a vertical axis and a horizontal arm cylinder: primitives only.
PRIMITIVES_URDF = """<robot name="prims">
  <link name="base"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.4 0.3 0.1"/></geometry></collision></link>
  <link name="turret"><collision><origin xyz="0 0 0.25"/><geometry><sphere radius="0.08"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
    <geometry><cylinder radius="0.04" length="0.5"/></geometry></collision></link>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="turret"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="pitch" type="revolute"><parent link="turret"/><child link="arm"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
</robot>"""
ORIGINS = {  # link → (shape, X_LS) as the URDF above writes them
    "base": ("box", [0.4, 0.3, 0.1], [0, 0, 0.05], [0, 0, 0]),
    "turret": ("sphere", 0.08, [0, 0, 0.25], [0, 0, 0]),
    "arm": ("cylinder", [0.04, 0.5], [0.3, 0, 0], [0, np.pi / 2, 0]),
}
PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02]
PANDA_FOLDED = [0.0, 0.3, 0.0, -3.0, 0.0, 0.5, 0.0, 0.0]  # forearm folded back onto the shoulder


def rpy_matrix(rpy: list[float]) -> np.ndarray:
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def pose(translation: list[float], rpy: list[float] = (0, 0, 0)) -> np.ndarray:  # type: ignore[assignment]
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = rpy_matrix(list(rpy)), translation
    return X


def link_poses(client: TestClient, robot: str, q: list[float], frames: list[str]) -> dict[str, np.ndarray]:
    r = client.post(f"/robots/{robot}/fk", json={"q": q, "frames": frames})
    assert r.status_code == 200, r.text
    return {name: np.array(p["matrix"]) for name, p in r.json()["poses"].items()}


def reference_shapes(client: TestClient, robot: str, q: list[float]) -> dict[str, ref.Shape]:
    """The primitive robot's shapes in the world, from /fk and the URDF's collision origins."""
    X_WL = link_poses(client, robot, q, list(ORIGINS))
    shapes: dict[str, ref.Shape] = {}
    for link, (kind, size, xyz, rpy) in ORIGINS.items():
        shapes[link] = world_shape(kind, X_WL[link] @ pose(xyz, rpy), size)
    return shapes


def world_shape(kind: str, X: np.ndarray, size: Any) -> ref.Shape:
    """The reference shape of a kind and size (the contract's conventions) at the world pose X."""
    if kind == "box":
        return ref.Box(X, np.array(size))
    if kind == "sphere":
        return ref.Sphere(X, size)
    if kind == "cylinder":
        return ref.Cylinder(X, size[0], size[1])
    if kind == "capsule":
        return ref.Capsule(X, size[0], size[1])
    return ref.HalfSpace(X)


@pytest.fixture
def prims(client: TestClient) -> str:
    r = client.post("/robots", json={"urdf": PRIMITIVES_URDF})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def collisions(client: TestClient, robot: str, **body: Any) -> dict[str, Any]:
    r = client.post(f"/robots/{robot}/collisions", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def assert_on_surface(shape: ref.Shape, point: np.ndarray) -> None:
    """The point is on the shape's surface: its reference distance to a tiny sphere there is zero."""
    probe = ref.Sphere(pose(list(point)), 1e-9)
    assert abs(ref.distance(shape, probe).distance + 1e-9) < 1e-7


# ----------------------------------------------------------------------------- the collision model
def test_summary_counts_shapes_and_pairs_and_says_where_the_pairs_came_from(client: TestClient, prims: str) -> None:
    assert client.get(f"/robots/{prims}").json()["collision"] == {"geometries": 3, "pairs": 1, "pairs_from": "adjacent+sampled"}
    # panda ships an SRDF: 17 shapes, 123 pairs between moving bodies, 44 left once its disabled pairs are removed
    assert client.get("/robots/panda").json()["collision"] == {"geometries": 17, "pairs": 44, "pairs_from": "srdf"}
    assert client.get("/robots/puma560").json()["collision"]["pairs_from"] == "adjacent+sampled"


def test_a_robot_without_collision_shapes_answers_422_saying_so(client: TestClient) -> None:
    urdf = PRIMITIVES_URDF.replace("<collision>", "<visual>").replace("</collision>", "</visual>")
    robot = client.post("/robots", json={"urdf": urdf}).json()["id"]
    assert client.get(f"/robots/{robot}").json()["collision"] == {"geometries": 0, "pairs": 0, "pairs_from": "none"}
    r = client.post(f"/robots/{robot}/collisions", json={"q": [0, 0]})
    assert r.status_code == 422 and "no collision geometry" in r.json()["detail"]


def test_a_mesh_the_service_was_not_given_is_named_and_never_read(client: TestClient) -> None:
    urdf = PRIMITIVES_URDF.replace('<sphere radius="0.08"/>', '<mesh filename="file:///etc/passwd"/>')
    robot = client.post("/robots", json={"urdf": urdf}).json()["id"]
    r = client.post(f"/robots/{robot}/collisions", json={"q": [0, 0]})
    assert r.status_code == 422 and "file:///etc/passwd" in r.json()["detail"] and "turret" in r.json()["detail"]


# ----------------------------------------------------------------------------- distances against the reference
@pytest.mark.parametrize("q", [[0.0, 0.0], [0.7, -0.8], [-2.0, -1.0], [1.0, 0.4]])
def test_self_distance_of_separated_primitives_equals_the_reference(client: TestClient, prims: str, q: list[float]) -> None:
    answer = collisions(client, prims, q=q, distance=True)
    shapes = reference_shapes(client, prims, q)
    expected = ref.distance(shapes["base"], shapes["arm"])  # the one pair left: base and arm are not adjacent
    closest = answer["closest"]
    assert (closest["a"], closest["b"]) == ("base", "arm")
    assert abs(answer["min_distance"] - expected.distance) < 1e-9
    assert expected.distance > 1e-3 and not answer["in_collision"] and answer["pairs"] == []
    if expected.distance > 1e-6:
        a, b = np.array(closest["points"])
        assert_on_surface(shapes["base"], a)
        assert_on_surface(shapes["arm"], b)
        np.testing.assert_allclose(closest["normal"], (b - a) / np.linalg.norm(b - a), atol=1e-9)
        np.testing.assert_allclose(closest["normal"], expected.normal, atol=1e-6)


def test_the_arm_pitched_down_into_the_base_collides_as_the_reference_says(client: TestClient, prims: str) -> None:
    q = [0.0, 1.6]  # the cylinder pitched down through the box
    answer = collisions(client, prims, q=q, distance=True)
    shapes = reference_shapes(client, prims, q)
    assert answer["in_collision"] and answer["pairs"] == [{"a": "base", "b": "arm"}]
    assert ref.in_collision(shapes["base"], shapes["arm"])
    assert answer["min_distance"] < 0


@pytest.mark.parametrize(
    "obstacle",
    [
        {"shape": "sphere", "size": 0.1, "pose": {"translation": [0.5, 0.3, 0.45]}},
        {"shape": "box", "size": [0.2, 0.1, 0.3], "pose": {"translation": [0.1, -0.5, 0.3], "rpy": [0.2, 0.1, 0.4]}},
        {"shape": "capsule", "size": [0.05, 0.4], "pose": {"translation": [-0.3, 0.4, 0.6], "rpy": [1.0, 0.0, 0.3]}},
        {"shape": "halfspace", "pose": {"translation": [0.0, 0.0, -0.02]}},
    ],
    ids=["sphere", "box", "capsule", "halfspace"],
)
def test_obstacle_distance_is_the_reference_minimum_over_the_robots_shapes(client: TestClient, prims: str, obstacle: dict[str, Any]) -> None:
    q = [0.4, 0.9]
    answer = collisions(client, prims, q=q, distance=True, self=False, obstacles=[{**obstacle, "name": "thing"}])
    shapes = reference_shapes(client, prims, q)
    X = pose(obstacle["pose"]["translation"], obstacle["pose"].get("rpy", [0, 0, 0]))
    world = world_shape(obstacle["shape"], X, obstacle.get("size"))
    per_link = {link: ref.distance(shape, world) for link, shape in shapes.items()}
    nearest = min(per_link, key=lambda k: per_link[k].distance)
    assert answer["closest"]["a"] == nearest and answer["closest"]["b"] == "thing"
    tolerance = 1e-6 if shapes[nearest].__class__ is ref.Cylinder and obstacle["shape"] in ("box", "capsule") else 1e-9
    assert abs(answer["min_distance"] - per_link[nearest].distance) < tolerance
    colliding = sorted(link for link, c in per_link.items() if c.distance < 0)
    assert sorted(p["a"] for p in answer["pairs"]) == colliding


def test_dh_links_are_capsules_along_the_textbook_segments(client: TestClient) -> None:
    """puma560 (standard DH): link i's capsule runs from o_{i-1} along z_{i-1} by d_i, then on to o_i (radius 0.05)."""
    table = client.get("/robots/catalog").json()
    assert any(e["name"] == "puma560" for e in table)
    q = [0.3, -0.6, 0.9, 0.2, 0.5, -0.4]
    frames = ["base"] + [f"link{i}" for i in range(1, 7)]
    X = link_poses(client, "puma560", q, frames)
    from tests.conftest import dh_table

    rows = dh_table("puma560")["links"]
    capsules = []
    for i, row in enumerate(rows, start=1):
        o_prev, z_prev, o_i = X[frames[i - 1]][:3, 3], X[frames[i - 1]][:3, 2], X[frames[i]][:3, 3]
        joint = o_prev + row.get("d", 0.0) * z_prev
        for start, end in ((o_prev, joint), (joint, o_i)):
            if np.linalg.norm(end - start) > 1e-12:
                capsules.append(segment_capsule(start, end, 0.05))
        if np.allclose(joint, o_prev) and np.allclose(o_i, joint):
            capsules.append(ref.Sphere(pose(list(joint)), 0.05))
    ball = ref.Sphere(pose([0.6, 0.2, 0.1]), 0.07)
    answer = collisions(client, "puma560", q=q, self=False, distance=True, obstacles=[{"shape": "sphere", "size": 0.07, "pose": {"translation": [0.6, 0.2, 0.1]}}])
    expected = min(ref.distance(c, ball).distance for c in capsules)
    assert abs(answer["min_distance"] - expected) < 1e-9


def segment_capsule(start: np.ndarray, end: np.ndarray, radius: float) -> ref.Capsule:
    axis = end - start
    length = float(np.linalg.norm(axis))
    z = axis / length
    x = np.cross([1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0], z)
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = np.column_stack([x, np.cross(z, x), z]), (start + end) / 2
    return ref.Capsule(X, radius, length)


def test_a_dh_radius_of_zero_leaves_the_link_without_a_shape(client: TestClient) -> None:
    links = [{"a": 0.5, "alpha": 0.0}, {"a": 0.4, "alpha": 0.0, "radius": 0.0}, {"a": 0.3, "alpha": 0.0, "radius": 0.1}]
    robot = client.post("/robots", json={"dh": {"name": "planar3", "convention": "standard", "links": links}}).json()
    assert robot["collision"]["geometries"] == 2
    obstacle = [{"shape": "sphere", "size": 0.05, "pose": {"translation": [1.2, 0.3, 0.0]}, "name": "ball"}]
    answer = collisions(client, robot["id"], q=[0, 0, 0], self=False, distance=True, obstacles=obstacle)
    # link3's capsule, radius 0.1, runs from (0.9, 0, 0) to (1.2, 0, 0): the ball is 0.3 − 0.1 − 0.05 away
    assert answer["closest"]["a"] == "link3" and abs(answer["min_distance"] - 0.15) < 1e-12


# ----------------------------------------------------------------------------- scene options
def test_margin_changes_the_flags_never_the_distance(client: TestClient, prims: str) -> None:
    q = [0.4, 0.5]
    plain = collisions(client, prims, q=q, distance=True)
    gap = plain["min_distance"]
    assert gap > 0 and not plain["in_collision"]
    padded = collisions(client, prims, q=q, distance=True, margin=gap + 1e-3)
    assert padded["in_collision"] and padded["pairs"] == [{"a": "base", "b": "arm"}]
    assert padded["min_distance"] == gap
    assert not collisions(client, prims, q=q, margin=gap - 1e-3)["in_collision"]


def test_ignored_pairs_are_not_checked(client: TestClient, prims: str) -> None:
    q = [0.0, 1.6]
    assert collisions(client, prims, q=q)["in_collision"]
    assert collisions(client, prims, q=q, ignore_pairs=[["arm", "base"]]) == {"form": "single", "in_collision": False, "pairs": []}
    ball = {"shape": "sphere", "size": 0.05, "pose": {"translation": [0, 0.1, 0.33]}, "name": "ball"}  # into the turret
    hit = collisions(client, prims, q=[0, 0], self=False, obstacles=[ball])
    assert hit["pairs"] == [{"a": "turret", "b": "ball"}]
    assert not collisions(client, prims, q=[0, 0], self=False, obstacles=[ball], ignore_pairs=[["ball", "turret"]])["in_collision"]


def test_an_attached_obstacle_moves_with_its_frame_and_equals_the_same_obstacle_in_the_world(client: TestClient, prims: str) -> None:
    q = [0.8, -1.1]
    X_WA = link_poses(client, prims, q, ["arm"])["arm"]
    X_AO = pose([0.6, 0.0, 0.1], [0.0, 0.3, 0.0])
    X_WO = X_WA @ X_AO
    held = {"shape": "box", "size": [0.1, 0.1, 0.1], "attach_to": "arm", "pose": {"matrix": X_AO.tolist()}, "name": "tool"}
    placed = {"shape": "box", "size": [0.1, 0.1, 0.1], "pose": {"matrix": X_WO.tolist()}, "name": "tool"}
    attached = collisions(client, prims, q=q, distance=True, self=False, obstacles=[held])
    in_world = collisions(client, prims, q=q, distance=True, self=False, obstacles=[placed], ignore_pairs=[["arm", "tool"]])
    assert abs(attached["min_distance"] - in_world["min_distance"]) < 1e-12  # the holding link is not checked
    assert attached["closest"]["a"] != "arm"


def test_a_batch_answers_each_configuration_as_alone_and_as_npy(client: TestClient, prims: str) -> None:
    qs = [[0.0, 0.0], [0.0, 1.6], [1.0, -0.5]]
    batch = collisions(client, prims, qs=qs, distance=True)
    assert batch["form"] == "batch"
    for k, q in enumerate(qs):
        one = collisions(client, prims, q=q, distance=True)
        assert [batch[f][k] for f in ("in_collision", "pairs", "min_distance", "closest")] == [one[f] for f in ("in_collision", "pairs", "min_distance", "closest")]
    flags = client.post(f"/robots/{prims}/collisions", json={"qs": qs}, headers={"accept": "application/x-npy"})
    assert flags.status_code == 200
    from io import BytesIO

    assert np.load(BytesIO(flags.content)).tolist() == [0.0, 1.0, 0.0]
    gaps = client.post(f"/robots/{prims}/collisions", json={"qs": qs, "distance": True}, headers={"accept": "application/x-npy"})
    np.testing.assert_array_equal(np.load(BytesIO(gaps.content)), batch["min_distance"])


def test_the_fixed_base_against_a_world_obstacle_is_the_reference_answer_in_every_configuration_of_a_batch(client: TestClient, prims: str) -> None:
    """The base box never moves, nor does a world obstacle: checked once per request, the same in each answer."""
    wall = {"shape": "box", "size": [0.1, 0.6, 0.6], "pose": {"translation": [0.22, 0.0, 0.1]}, "name": "wall"}  # 3 cm into the base
    qs = [[0.0, -1.2], [2.5, 0.3], [-1.0, -2.0]]
    batch = collisions(client, prims, qs=qs, distance=True, self=False, obstacles=[wall])
    world = world_shape("box", pose([0.22, 0.0, 0.1]), [0.1, 0.6, 0.6])
    for k, q in enumerate(qs):
        shapes = reference_shapes(client, prims, q)
        per_link = {link: ref.in_collision(shape, world) for link, shape in shapes.items()}
        assert per_link["base"] and sorted(p["a"] for p in batch["pairs"][k]) == sorted(link for link, hit in per_link.items() if hit)
        assert batch["closest"][k]["a"] == "base" and abs(batch["min_distance"][k] + 0.03) < 1e-9  # the overlap along x
        alone = collisions(client, prims, q=q, distance=True, self=False, obstacles=[wall])
        assert (alone["pairs"], alone["min_distance"], alone["closest"]) == (batch["pairs"][k], batch["min_distance"][k], batch["closest"][k])


# ----------------------------------------------------------------------------- mesh robots
def test_panda_folded_onto_itself_collides_and_its_ready_pose_is_free(client: TestClient) -> None:
    folded = collisions(client, "panda", q=PANDA_FOLDED)
    assert folded["in_collision"] and {"a": "panda_link1", "b": "panda_link6"} in folded["pairs"]
    ready = collisions(client, "panda", q=PANDA_READY, distance=True)
    assert not ready["in_collision"] and ready["pairs"] == [] and ready["min_distance"] > 0.01


def test_panda_over_a_table_hits_it_only_when_reaching_down(client: TestClient) -> None:
    table = [{"shape": "box", "size": [1.0, 1.0, 0.05], "pose": {"translation": [0.6, 0.0, 0.1]}, "name": "table"}]
    assert not collisions(client, "panda", q=PANDA_READY, obstacles=table)["in_collision"]
    down = [0.0, 1.2, 0.0, -0.8, 0.0, 2.0, 0.785, 0.02]  # the hand at z = 0.18, into the table top (0.075 to 0.125)
    hit = collisions(client, "panda", q=down, obstacles=table, self=False)
    assert hit["in_collision"] and all(p["b"] == "table" for p in hit["pairs"])
    assert {p["a"] for p in hit["pairs"]} & {"panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_link7"}


# ----------------------------------------------------------------------------- bad input, before any work
@pytest.mark.parametrize(
    ("obstacle", "words"),
    [
        ({"shape": "sphere", "size": -0.1}, "positive"),
        ({"shape": "box", "size": [1, 1]}, "[x, y, z]"),
        ({"shape": "cylinder", "size": [0.1, 0.0]}, "positive"),
        ({"shape": "halfspace", "size": 1.0}, "no size"),
        ({"shape": "blob", "size": 1.0}, "'box', 'sphere', 'cylinder', 'capsule' or 'halfspace'"),
        ({"shape": "sphere", "size": 0.1, "pose": {"quaternion": [0, 0, 0, 2]}}, "unit norm"),
    ],
)
def test_bad_obstacles_answer_422_naming_them(client: TestClient, prims: str, obstacle: dict[str, Any], words: str) -> None:
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0, 0], "obstacles": [obstacle]})
    assert r.status_code == 422 and words in r.text and "obstacles" in r.text


def test_non_finite_sizes_are_refused(client: TestClient, prims: str) -> None:
    body = b'{"q": [0, 0], "obstacles": [{"shape": "sphere", "size": NaN}]}'
    r = client.post(f"/robots/{prims}/collisions", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422


def test_too_many_obstacles_answer_413_naming_the_setting(client: TestClient, prims: str) -> None:
    ball = {"shape": "sphere", "size": 0.1}
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0, 0], "obstacles": [ball] * 257})
    assert r.status_code == 413 and "KINSERVE_MAX_OBSTACLES" in r.json()["detail"]


def test_unknown_names_and_empty_checks_are_refused(client: TestClient, prims: str) -> None:
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0, 0], "ignore_pairs": [["base", "ghost"]]})
    assert r.status_code == 422 and "ignore_pairs[0][1]" in r.json()["detail"] and "'ghost'" in r.json()["detail"]
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0, 0], "obstacles": [{"shape": "sphere", "size": 0.1, "attach_to": "nowhere"}]})
    assert r.status_code == 404 and "obstacles[0].attach_to" in r.json()["detail"]
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0, 0], "self": False})
    assert r.status_code == 422 and "nothing to check" in r.json()["detail"]
    r = client.post(f"/robots/{prims}/collisions", json={"q": [0, 0], "obstacles": [{"shape": "sphere", "size": 0.1, "name": "a"}] * 2})
    assert r.status_code == 422 and "'a'" in r.json()["detail"]


def test_expensive_mesh_distances_are_refused_at_the_door(client: TestClient) -> None:
    r = client.post("/robots/kinova/collisions", json={"qs": [[0.0] * 6] * 10_000, "distance": True})
    assert r.status_code == 413 and "KINSERVE_MAX_COMPUTE_SECONDS" in r.json()["detail"]


def test_panda_mesh_distances_are_never_below_their_convex_hulls(client: TestClient) -> None:
    """A convex hull contains its mesh, so the hulls' distance (coal's, from qhull) is a lower bound of the meshes'
    the service answers; on panda's collision meshes the two stay within a few centimetres."""
    import coal
    import pinocchio as pin

    from app.kinematics import ik
    from app.kinematics.collision import collision_model, transform
    from tests.conftest import builtin

    robot = builtin("panda")
    cm = collision_model(robot)
    assert not isinstance(cm, Exception)
    hulls = []
    for obj in cm.geometry.geometryObjects:
        shape = obj.geometry.clone()
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexRepresentation(False)
            shape = shape.convex
        hulls.append(shape)
    Q = ik.Limits.of(robot).random(np.random.default_rng(3), np.zeros((6, robot.dof)))
    answer = collisions(client, "panda", qs=Q.tolist(), distance=True)
    data, gdata = robot.model.createData(), pin.GeometryData(cm.geometry)
    checked = 0
    for b, q in enumerate(robot.configurations(Q)):
        if answer["in_collision"][b]:
            continue
        pin.updateGeometryPlacements(robot.model, data, cm.geometry, gdata, q)
        placed = [transform(X) for X in gdata.oMg]
        hull = min(
            coal.distance(hulls[p.first], placed[p.first], hulls[p.second], placed[p.second], coal.DistanceRequest(), coal.DistanceResult())
            for p in cm.geometry.collisionPairs
        )
        assert hull - 1e-6 <= answer["min_distance"][b] <= max(hull, 0.0) + 0.03
        checked += 1
    assert checked >= 3


# ----------------------------------------------------------------------------- the compiled checker
TABLE = {"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0.0, 0.0, -0.03]}, "name": "table"}


@pytest.mark.parametrize("robot", ["panda", "ur5", "prims"])
def test_answers_are_the_same_bytes_with_the_compiled_checker_and_with_kinserve_core_numpy(tmp_path: Path, robot: str) -> None:
    """The self-collision pairs of a batch go to the compiled checker (src/collide.cpp), on two threads here, or to
    the Python loop with KINSERVE_CORE=numpy: JSON answers and .npy answers (JSON and .npy bodies) are the same
    bytes, with margins, ignored pairs, obstacles, segments and stopping at the first pair (the IK's checks)."""
    from io import BytesIO

    from app.kinematics import core
    from app.kinematics.collision import Checker
    from tests.conftest import client_with
    from tests.kinematics.conftest import need_core

    need_core()
    rng = np.random.default_rng(7)
    dof = {"panda": 8, "ur5": 6, "prims": 2}[robot]
    qs = rng.uniform(-3.0, 3.0, (400, dof)).tolist()
    bodies: list[dict[str, Any]] = [
        {"qs": qs},
        {"qs": qs, "margin": 0.02},
        {"qs": qs, "obstacles": [TABLE]},
        {"qs": qs[:100], "margin": 0.01, "obstacles": [TABLE], "q_ends": qs[100:200]},
    ]
    if robot != "prims":  # its only pair would be ignored
        pairs = {"panda": [["panda_link0", "panda_link6"], ["panda_link2", "panda_link7"]], "ur5": [["base_link", "wrist_3_link"]]}[robot]
        bodies.append({"qs": qs, "ignore_pairs": pairs, "margin": 0.02})
    else:
        bodies.append({"qs": qs[:50], "distance": True, "obstacles": [TABLE]})
    npy_body = BytesIO()
    np.save(npy_body, np.array(qs))
    answers: dict[str, list[bytes]] = {}
    kept = core._policy
    try:
        for mode, settings in (("numpy", {"core": "numpy"}), ("compiled", {"core": "auto", "threads": 2})):
            with client_with(tmp_path / mode, **settings) as client:
                name = client.post("/robots", json={"urdf": PRIMITIVES_URDF}).json()["id"] if robot == "prims" else robot
                got = []
                for body in bodies:
                    r = client.post(f"/robots/{name}/collisions", json=body)
                    assert r.status_code == 200, r.text
                    got.append(r.content)
                    if "q_ends" not in body:
                        r = client.post(f"/robots/{name}/collisions", json=body, headers={"accept": "application/x-npy"})
                        assert r.status_code == 200, r.text
                        got.append(r.content)
                ik = {"targets": _targets(client, name, qs[:8]), "avoid_collisions": True, "obstacles": [TABLE], "restarts": 3}
                r = client.post(f"/robots/{name}/ik", json=ik)
                assert r.status_code == 200, r.text
                got.append(r.content)
                r = client.post(f"/robots/{name}/collisions", content=npy_body.getvalue(),
                                headers={"content-type": "application/x-npy", "accept": "application/x-npy"})
                assert r.status_code == 200, r.text
                got.append(r.content)
                if robot != "prims":  # the checker is built with the model where batches use it, and only there
                    cm = client.app.state.registry.builtin(robot).collision_cache  # type: ignore[attr-defined]
                    assert cm.checker is None if mode == "numpy" else isinstance(cm.checker, Checker)
                answers[mode] = got
    finally:
        core._policy = kept
    assert any(b"true" in a for a in answers["numpy"][:1]), "nothing collides: nothing to compare"
    assert answers["compiled"] == answers["numpy"]


def _targets(client: TestClient, robot: str, qs: list[list[float]]) -> list[dict[str, Any]]:
    poses = client.post(f"/robots/{robot}/fk", json={"qs": qs}).json()["poses"]
    return [{"matrix": next(iter(p.values()))["matrix"]} for p in poses]
