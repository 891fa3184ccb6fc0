"""The collision reference against hand-computed cases, its own invariants (rigid motion, mirror, points on the
surfaces), GJK against the closed forms, SAT against sampled containment, and coal (the library the service uses)."""

from __future__ import annotations

import itertools

import coal
import numpy as np
import pytest

from app.reference import collision as col
from app.reference.collision import Box, Capsule, Contact, Cylinder, HalfSpace, Sphere
from app.reference.rotations import homogeneous, matrix_from_quaternion, rot_axis, rotx, roty, trans

TOL = 1e-9
KINDS = ("sphere", "capsule", "cylinder", "box")
CLOSED_FORM = [("sphere", "sphere"), ("sphere", "capsule"), ("capsule", "capsule"), ("sphere", "box"), ("capsule", "box"), ("sphere", "cylinder")]


def random_pose(rng: np.random.Generator, spread: float = 1.0) -> np.ndarray:
    return homogeneous(matrix_from_quaternion(rng.normal(size=4)), rng.uniform(-spread, spread, 3))


def random_shape(kind: str, rng: np.random.Generator, spread: float = 1.0) -> col.Shape:
    X = random_pose(rng, spread)
    r, length = rng.uniform(0.1, 0.5), rng.uniform(0.0, 1.0)
    if kind == "sphere":
        return Sphere(X, r)
    if kind == "capsule":
        return Capsule(X, r, length)
    if kind == "cylinder":
        return Cylinder(X, r, length + 0.1)
    if kind == "box":
        return Box(X, rng.uniform(0.1, 1.0, 3))
    return HalfSpace(X)


def sdf(shape: col.Shape, p_W: np.ndarray) -> float:
    """The shape's own implicit function: signed distance from p_W to its surface (< 0 inside)."""
    X = shape.X_WS
    p = X[:3, :3].T @ (p_W - X[:3, 3])
    if isinstance(shape, Sphere):
        return float(np.linalg.norm(p) - shape.radius)
    if isinstance(shape, Capsule):
        return float(np.linalg.norm(p - [0, 0, np.clip(p[2], -shape.length / 2, shape.length / 2)]) - shape.radius)
    if isinstance(shape, Cylinder):
        d = np.array([np.hypot(p[0], p[1]) - shape.radius, abs(p[2]) - shape.length / 2])
        return float(min(d.max(), 0.0) + np.linalg.norm(np.maximum(d, 0.0)))
    if isinstance(shape, Box):
        q = np.abs(p) - shape.size / 2
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))
    return float(p[2])


def assert_well_formed(a: col.Shape, b: col.Shape, c: Contact, tol: float = TOL) -> None:
    """point_a on a, point_b on b, a unit normal, and point_b − point_a = distance·normal."""
    assert abs(sdf(a, c.point_a)) < tol
    assert abs(sdf(b, c.point_b)) < tol
    assert np.linalg.norm(c.normal) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(c.point_b - c.point_a, c.distance * c.normal, atol=tol)


def assert_contact(c: Contact, d: float, point_a: list[float], point_b: list[float], normal: list[float]) -> None:
    assert c.distance == pytest.approx(d, abs=TOL)
    np.testing.assert_allclose(c.point_a, point_a, atol=TOL)
    np.testing.assert_allclose(c.point_b, point_b, atol=TOL)
    np.testing.assert_allclose(c.normal, normal, atol=TOL)


def moved(shape: col.Shape, T: np.ndarray) -> col.Shape:
    """The same shape carried by the rigid motion T (world to world)."""
    sizes = {Sphere: ("radius",), Capsule: ("radius", "length"), Cylinder: ("radius", "length"), Box: ("size",), HalfSpace: ()}
    return type(shape)(T @ shape.X_WS, *(getattr(shape, f) for f in sizes[type(shape)]))  # type: ignore[arg-type]


# ---- hand-computed closed forms ---------------------------------------------------------------------------------


def test_two_unit_spheres_3_m_apart_are_1_m_apart_along_x() -> None:
    assert_contact(col.distance(Sphere(trans(), 1.0), Sphere(trans(3.0), 1.0)), 1.0, [1, 0, 0], [2, 0, 0], [1, 0, 0])


def test_overlapping_spheres_distance_is_minus_the_depth_with_each_point_on_its_own_sphere() -> None:
    assert_contact(col.distance(Sphere(trans(), 1.0), Sphere(trans(0, 1.5), 1.0)), -0.5, [0, 1, 0], [0, 0.5, 0], [0, 1, 0])


def test_sphere_centre_inside_a_capsule_separates_radially() -> None:
    """Centre 0.1 m off the axis: depth 0.7 − 0.1; the capsule moves −x until its +x side (0.5) meets the sphere's −x side."""
    c = col.distance(Sphere(trans(0.1, 0, 0.3), 0.2), Capsule(trans(), 0.5, 2.0))
    assert_contact(c, 0.1 - 0.7, [-0.1, 0, 0.3], [0.5, 0, 0.3], [-1, 0, 0])


def test_sphere_beyond_the_capsule_end_measures_to_the_end_cap() -> None:
    c = col.distance(Sphere(trans(0, 0, 3.0), 0.5), Capsule(trans(), 0.5, 2.0))
    assert_contact(c, 1.0, [0, 0, 2.5], [0, 0, 1.5], [0, 0, -1])


def test_capsule_capsule_parallel_segments_distance_is_the_gap() -> None:
    """Two capsules along z, 1 m apart in x and overlapping in z: 1 − 0.2 − 0.3, along +x, with the z of the points in the overlap."""
    c = col.distance(Capsule(trans(), 0.2, 2.0), Capsule(trans(1.0, 0, 0.5), 0.3, 2.0))
    assert c.distance == pytest.approx(0.5, abs=TOL)
    np.testing.assert_allclose(c.normal, [1, 0, 0], atol=TOL)
    assert -0.5 - TOL <= c.point_a[2] <= 1.0 + TOL
    np.testing.assert_allclose(c.point_a[:2], [0.2, 0], atol=TOL)
    np.testing.assert_allclose(c.point_b - c.point_a, [0.5, 0, 0], atol=TOL)


def test_capsule_capsule_collinear_segments_measure_end_to_end() -> None:
    c = col.distance(Capsule(trans(), 0.1, 1.0), Capsule(trans(0, 0, 2.0), 0.2, 1.0))
    assert_contact(c, 1.0 - 0.3, [0, 0, 0.6], [0, 0, 1.3], [0, 0, 1])


def test_capsule_capsule_skew_segments_meet_at_their_common_perpendicular() -> None:
    """A along z through the origin, B along x at y = 3, z = 0.5: closest points (0, 0, 0.5) and (0, 3, 0.5)."""
    c = col.distance(Capsule(trans(), 0.25, 2.0), Capsule(trans(0, 3.0, 0.5) @ homogeneous(roty(np.pi / 2)), 0.5, 4.0))
    assert_contact(c, 2.25, [0, 0.25, 0.5], [0, 2.5, 0.5], [0, 1, 0])


def test_capsule_capsule_crossing_segments_penetrate_by_the_radii_sum_along_their_common_normal() -> None:
    c = col.distance(Capsule(trans(), 0.25, 2.0), Capsule(homogeneous(roty(np.pi / 2)), 0.5, 2.0))
    assert c.distance == pytest.approx(-0.75, abs=TOL)
    assert abs(c.normal @ [0, 0, 1]) < TOL and abs(c.normal @ [1, 0, 0]) < TOL
    assert_well_formed(Capsule(trans(), 0.25, 2.0), Capsule(homogeneous(roty(np.pi / 2)), 0.5, 2.0), c)


def test_sphere_box_face_edge_and_corner_regions() -> None:
    box = Box(trans(), [2.0, 2.0, 2.0])
    assert_contact(col.distance(Sphere(trans(2.0, 0.5, 0), 0.5), box), 0.5, [1.5, 0.5, 0], [1, 0.5, 0], [-1, 0, 0])
    s = np.sqrt(2.0)
    c = col.distance(Sphere(trans(2.0, 2.0, 0.3), 0.5), box)
    assert_contact(c, s - 0.5, [2 - 0.5 / s, 2 - 0.5 / s, 0.3], [1, 1, 0.3], [-1 / s, -1 / s, 0])
    k = 1 / np.sqrt(3.0)
    c = col.distance(Sphere(trans(2.0, 2.0, 2.0), 0.5), box)
    assert_contact(c, np.sqrt(3.0) - 0.5, [2 - 0.5 * k, 2 - 0.5 * k, 2 - 0.5 * k], [1, 1, 1], [-k, -k, -k])


def test_sphere_centre_inside_a_box_leaves_by_the_nearest_face() -> None:
    """Centre 0.1 m inside the +y face: depth r + 0.1; the box moves −y (normal from sphere to box is −y)."""
    c = col.distance(Sphere(trans(0.2, 0.9, 0), 0.3), Box(trans(), [2.0, 2.0, 2.0]))
    assert_contact(c, -0.4, [0.2, 0.6, 0], [0.2, 1.0, 0], [0, -1, 0])


def test_sphere_box_in_a_rotated_box_frame() -> None:
    """Box rotated 90° about z: its x size (4) lies along world y."""
    c = col.distance(Sphere(trans(0, 3.0, 0), 0.5), Box(homogeneous(rot_axis([0, 0, 1], np.pi / 2)), [4.0, 1.0, 1.0]))
    assert_contact(c, 0.5, [0, 2.5, 0], [0, 2, 0], [0, -1, 0])


def test_capsule_over_a_box_edge_measures_to_the_edge() -> None:
    """A capsule along y at x = z = 2 above the box's edge x = z = 1: √2 − r along −(1, 0, 1)/√2."""
    s = np.sqrt(2.0)
    c = col.distance(Capsule(trans(2.0, 0.3, 2.0) @ homogeneous(rotx(np.pi / 2)), 0.1, 4.0), Box(trans(), [2.0, 2.0, 2.0]))
    assert c.distance == pytest.approx(s - 0.1, abs=TOL)
    np.testing.assert_allclose(c.normal, [-1 / s, 0, -1 / s], atol=TOL)
    np.testing.assert_allclose(c.point_b[[0, 2]], [1, 1], atol=TOL)


def test_capsule_through_a_box_leaves_by_the_nearest_face_plus_its_radius() -> None:
    """The segment runs inside the box 0.1 m from its +x face: depth 0.1 + 0.2, the box moves −x."""
    a, b = Capsule(trans(0.9, 0, 0), 0.2, 4.0), Box(trans(), [2.0, 2.0, 2.0])
    c = col.distance(a, b)
    assert c.distance == pytest.approx(-0.3, abs=TOL)
    np.testing.assert_allclose(c.normal, [-1, 0, 0], atol=TOL)
    np.testing.assert_allclose([c.point_a[0], c.point_b[0]], [0.7, 1.0], atol=TOL)
    assert_well_formed(a, b, c)


def test_capsule_penetrating_a_box_face_uses_the_radius() -> None:
    """Segment 0.1 m above the top face, radius 0.3: depth 0.2 straight down."""
    a, b = Capsule(trans(0, 0, 1.1) @ homogeneous(roty(np.pi / 2)), 0.3, 1.0), Box(trans(), [2.0, 2.0, 2.0])
    c = col.distance(a, b)
    assert c.distance == pytest.approx(-0.2, abs=TOL)
    np.testing.assert_allclose(c.normal, [0, 0, -1], atol=TOL)
    assert_well_formed(a, b, c)


def test_zero_length_capsule_against_a_box_is_the_sphere_box_answer() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        X, box = random_pose(rng, 1.0), random_shape("box", rng, 0.3)
        r = rng.uniform(0.05, 0.5)
        s, c = col.distance(Sphere(X, r), box), col.distance(Capsule(X, r, 0.0), box)
        assert c.distance == pytest.approx(s.distance, abs=TOL)
        np.testing.assert_allclose(c.normal, s.normal, atol=1e-7)


def test_halfspace_against_each_shape_uses_its_lowest_point() -> None:
    ground = HalfSpace(trans())
    assert_contact(col.distance(Sphere(trans(0, 0, 0.5), 1.0), ground), -0.5, [0, 0, -0.5], [0, 0, 0], [0, 0, -1])
    t = 0.3
    tilted = homogeneous(roty(t), [0, 0, 1.0])
    c = col.distance(Capsule(tilted, 0.2, 1.0), ground)
    assert c.distance == pytest.approx(1.0 - 0.5 * np.cos(t) - 0.2, abs=TOL)
    c = col.distance(Cylinder(tilted, 0.2, 1.0), ground)
    assert c.distance == pytest.approx(1.0 - 0.5 * np.cos(t) - 0.2 * np.sin(t), abs=TOL)
    c = col.distance(Box(homogeneous(rotx(np.pi / 4), [0, 0, 0.5]), [1.0, 1.0, 1.0]), ground)
    assert c.distance == pytest.approx(0.5 - np.sqrt(0.5), abs=TOL)
    np.testing.assert_allclose(c.point_a[1:], [0, 0.5 - np.sqrt(0.5)], atol=TOL)
    np.testing.assert_allclose(c.normal, [0, 0, -1], atol=TOL)


def test_halfspace_is_the_side_below_its_pose_xy_plane() -> None:
    """Flipped (rotated π about x) the solid side is above z = 1: a sphere at z = 0 is 1 − r away, normal +z."""
    c = col.distance(Sphere(trans(), 0.25), HalfSpace(homogeneous(rotx(np.pi), [0, 0, 1.0])))
    assert_contact(c, 0.75, [0, 0, 0.25], [0, 0, 1], [0, 0, 1])


def test_sphere_cylinder_cap_side_rim_and_inside_cases() -> None:
    cyl = Cylinder(trans(), 1.0, 2.0)
    assert_contact(col.distance(Sphere(trans(0.5, 0, 3.0), 0.5), cyl), 1.5, [0.5, 0, 2.5], [0.5, 0, 1], [0, 0, -1])
    assert_contact(col.distance(Sphere(trans(0, 3.0, 0.5), 0.5), cyl), 1.5, [0, 2.5, 0.5], [0, 1, 0.5], [0, -1, 0])
    s = np.sqrt(2.0)
    assert_contact(col.distance(Sphere(trans(2.0, 0, 2.0), 0.5), cyl), s - 0.5, [2 - 0.5 / s, 0, 2 - 0.5 / s], [1, 0, 1], [-1 / s, 0, -1 / s])
    assert_contact(col.distance(Sphere(trans(0.9, 0, 0), 0.5), cyl), -0.6, [0.4, 0, 0], [1, 0, 0], [-1, 0, 0])
    assert_contact(col.distance(Sphere(trans(0, 0, -0.8), 0.5), cyl), -0.7, [0, 0, -0.3], [0, 0, -1], [0, 0, 1])


# ---- invariants on random configurations ----------------------------------------------------------------------


def all_pairs() -> list[tuple[str, str]]:
    return list(itertools.combinations_with_replacement(KINDS, 2)) + [(k, "halfspace") for k in KINDS]


def contact_or_none(a: col.Shape, b: col.Shape) -> Contact | None:
    return col.distance(a, b)


@pytest.mark.parametrize(("kind_a", "kind_b"), all_pairs())
def test_points_lie_on_each_surface_and_differ_by_distance_times_normal(kind_a: str, kind_b: str) -> None:
    rng = np.random.default_rng(11)
    done = 0
    for _ in range(60):
        a, b = random_shape(kind_a, rng), random_shape(kind_b, rng, 0.5)
        c = contact_or_none(a, b)
        if c is not None:
            # overlapping cylinder pairs: the points are GJK's on the touching shapes (curved: ~1e-6, module docstring)
            curved_overlap = c.distance < 0 and "cylinder" in (kind_a, kind_b) and "sphere" not in (kind_a, kind_b)
            assert_well_formed(a, b, c, 1e-6 if curved_overlap else TOL)
            done += 1
    assert done >= 20


@pytest.mark.parametrize(("kind_a", "kind_b"), all_pairs())
def test_distance_b_a_is_the_mirror_of_distance_a_b(kind_a: str, kind_b: str) -> None:
    rng = np.random.default_rng(12)
    for _ in range(30):
        a, b = random_shape(kind_a, rng), random_shape(kind_b, rng, 0.5)
        ab, ba = contact_or_none(a, b), contact_or_none(b, a)
        assert (ab is None) == (ba is None)
        if ab is not None and ba is not None:
            assert ab.distance == ba.distance
            np.testing.assert_array_equal(ab.point_a, ba.point_b)
            np.testing.assert_array_equal(ab.point_b, ba.point_a)
            np.testing.assert_array_equal(ab.normal, -ba.normal)


@pytest.mark.parametrize(("kind_a", "kind_b"), all_pairs())
def test_a_rigid_motion_of_both_shapes_moves_the_points_and_normal_and_keeps_the_distance(kind_a: str, kind_b: str) -> None:
    """Apart, the normal is unique (the Minkowski difference's point nearest the origin), and so are the points when
    one shape is a sphere. GJK on a curved surface pins the direction to ~√(1e-12): 1e-5 there."""
    rng = np.random.default_rng(13)
    tol = 1e-5 if "cylinder" in (kind_a, kind_b) and "sphere" not in (kind_a, kind_b) and kind_b != "halfspace" else 1e-7
    for _ in range(30):
        a, b = random_shape(kind_a, rng), random_shape(kind_b, rng, 0.5)
        c = contact_or_none(a, b)
        if c is None:
            continue
        T = random_pose(rng, 3.0)
        ct = col.distance(moved(a, T), moved(b, T))
        assert ct.distance == pytest.approx(c.distance, abs=TOL)
        if c.distance > 1e-3:
            np.testing.assert_allclose(ct.normal, T[:3, :3] @ c.normal, atol=tol)
            if kind_a == "sphere":
                np.testing.assert_allclose(ct.point_a, T[:3, :3] @ c.point_a + T[:3, 3], atol=tol)
                np.testing.assert_allclose(ct.point_b, T[:3, :3] @ c.point_b + T[:3, 3], atol=tol)


# ---- GJK against the closed forms, and penetration checks --------------------------------------------------------


@pytest.mark.parametrize(("kind_a", "kind_b"), CLOSED_FORM)
def test_gjk_agrees_with_the_closed_form_when_apart(kind_a: str, kind_b: str) -> None:
    rng = np.random.default_rng(21)
    done = 0
    for _ in range(80):
        a, b = random_shape(kind_a, rng, 1.5), random_shape(kind_b, rng, 1.5)
        exact = col.distance(a, b)
        if exact.distance < 1e-3:
            continue
        g = col.gjk_distance(a, b)
        assert g.distance == pytest.approx(exact.distance, abs=TOL)
        assert_well_formed(a, b, g, 1e-7)
        done += 1
    assert done >= 20


def test_gjk_cylinder_pairs_measure_hand_computed_gaps() -> None:
    """Cap over cap 0.2, side by side 0.3 (parallel and crossed), side against a box face 0.2, capsule beside 0.2."""
    cyl = Cylinder(trans(), 0.5, 1.0)
    assert col.distance(cyl, Cylinder(trans(0.3, 0.1, 1.2), 0.5, 1.0)).distance == pytest.approx(0.2, abs=1e-12)
    assert col.distance(cyl, Cylinder(trans(1.3, 0, 0.2), 0.5, 1.0)).distance == pytest.approx(0.3, abs=1e-12)
    c = col.distance(cyl, Cylinder(trans(1.3, 0, 0) @ homogeneous(rotx(np.pi / 2)), 0.5, 1.0))
    assert_contact(c, 0.3, [0.5, 0, 0], [0.8, 0, 0], [1, 0, 0])
    c = col.distance(cyl, Box(trans(0.8, 0, 0), [0.2, 3.0, 3.0]))
    assert c.distance == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(c.normal, [1, 0, 0], atol=1e-12)
    c = col.distance(Capsule(trans(), 0.1, 1.0), Cylinder(trans(0.8, 0, 0.3), 0.5, 1.0))
    assert c.distance == pytest.approx(0.2, abs=1e-12)


def test_overlapping_cylinder_pairs_separate_by_hand_computed_depths() -> None:
    """Caps overlapping 0.2 (coaxial), sides overlapping 0.2 (parallel, long), crossed at right angles overlapping 0.1
    (sideways), a cylinder 0.03 into a box's top face, and a capsule whose segment is inside a cylinder by 0.1."""
    cyl = Cylinder(trans(), 0.5, 1.0)
    c = col.distance(cyl, Cylinder(trans(0, 0, 0.8), 0.5, 1.0))
    assert_contact(c, -0.2, [0, 0, 0.5], [0, 0, 0.3], [0, 0, 1])
    c = col.distance(Cylinder(trans(), 0.5, 2.0), Cylinder(trans(0.8, 0, 0), 0.5, 2.0))
    assert c.distance == pytest.approx(-0.2, abs=TOL)
    np.testing.assert_allclose(c.normal, [1, 0, 0], atol=1e-7)
    c = col.distance(Cylinder(trans(), 0.5, 3.0), Cylinder(trans(0, 0.9, 0) @ homogeneous(roty(np.pi / 2)), 0.5, 3.0))
    assert c.distance == pytest.approx(-0.1, abs=TOL)
    np.testing.assert_allclose(c.normal, [0, 1, 0], atol=1e-7)
    c = col.distance(Cylinder(trans(0, 0, 0.47), 0.2, 1.0), Box(trans(0, 0, -0.5), [2.0, 2.0, 1.0]))
    assert c.distance == pytest.approx(-0.03, abs=TOL)
    np.testing.assert_allclose(c.normal, [0, 0, -1], atol=1e-7)
    c = col.distance(Capsule(trans(0.4, 0, 0), 0.1, 1.0), Cylinder(trans(), 0.5, 2.0))
    assert c.distance == pytest.approx(-0.2, abs=TOL)
    np.testing.assert_allclose(c.normal, [-1, 0, 0], atol=1e-7)


@pytest.mark.parametrize(("kind_a", "kind_b"), [("capsule", "cylinder"), ("cylinder", "cylinder"), ("cylinder", "box")])
def test_penetration_depth_is_attained_and_never_deeper_than_any_sampled_direction(kind_a: str, kind_b: str) -> None:
    """The depth is a separation its normal attains (moving b by depth·normal makes the shapes touch), and no direction
    of a dense sample separates them by less."""
    rng = np.random.default_rng(64)
    U = rng.normal(size=(4000, 3))
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    done = 0
    for _ in range(40):
        a, b = random_shape(kind_a, rng, 0.3), random_shape(kind_b, rng, 0.3)
        c = col.distance(a, b)
        if c.distance > -1e-2:
            continue
        assert projection_overlap(a, b, c.normal) == pytest.approx(-c.distance, abs=1e-12)
        assert (col.support_values(a, U) + col.support_values(b, -U)).min() >= -c.distance - 1e-12
        assert_well_formed(a, b, c, 1e-6)
        done += 1
    assert done >= 10


def test_capsule_cylinder_penetration_is_exact_while_the_segment_stays_outside() -> None:
    """Segment along z at x = 0.6 beside a radius-0.5 cylinder: 0.1 − r."""
    c = col.distance(Capsule(trans(0.6, 0, 0), 0.3, 0.5), Cylinder(trans(), 0.5, 2.0))
    assert_contact(c, -0.2, [0.3, 0, c.point_a[2]], [0.5, 0, c.point_a[2]], [-1, 0, 0])


def projection_overlap(a: col.Shape, b: col.Shape, u: np.ndarray) -> float:
    """How far b must move along u to clear a, from the support points (independent of the SAT code)."""
    return float(col.support(a, u) @ u - col.support(b, -u) @ u)


@pytest.mark.parametrize("kind_a", ["box", "capsule"])
def test_box_penetration_depth_is_the_smallest_overlap_over_every_direction(kind_a: str) -> None:
    """For convex shapes the depth is min over unit u of the projection overlap: the returned normal attains it and
    no sampled direction does better; moving b by −distance·normal leaves them touching."""
    rng = np.random.default_rng(31)
    done = 0
    for _ in range(60):
        a, b = random_shape(kind_a, rng, 0.3), random_shape("box", rng, 0.3)
        c = col.distance(a, b)
        if c.distance > -1e-3:
            continue
        assert projection_overlap(a, b, c.normal) == pytest.approx(-c.distance, abs=TOL)
        U = rng.normal(size=(300, 3))
        for u in U / np.linalg.norm(U, axis=1, keepdims=True):
            assert projection_overlap(a, b, u) >= -c.distance - TOL
        X = b.X_WS.copy()
        X[:3, 3] -= c.distance * c.normal
        b_touching = Box(X, b.size)  # type: ignore[union-attr]
        assert abs(col.distance(a, b_touching).distance) < TOL
        X[:3, 3] += 1e-6 * c.normal
        assert col.distance(a, Box(X, b.size)).distance == pytest.approx(1e-6, abs=TOL)  # type: ignore[union-attr]
        assert_well_formed(a, b, c)
        done += 1
    assert done >= 10


def test_separating_axis_flag_matches_sampled_containment_on_random_box_pairs() -> None:
    """A sampled point of a inside b means overlap; no overlap found by sampling leaves only a shallow one (< the grid step)."""
    rng = np.random.default_rng(41)
    g = np.linspace(-0.5, 0.5, 21)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    both = 0
    for _ in range(150):
        a, b = random_shape("box", rng, 0.6), random_shape("box", rng, 0.6)
        P_W = (grid * a.size) @ a.X_WS[:3, :3].T + a.X_WS[:3, 3]  # type: ignore[union-attr]
        P_B = (P_W - b.X_WS[:3, 3]) @ b.X_WS[:3, :3]
        sampled = bool(np.any(np.all(np.abs(P_B) < b.size / 2, axis=1)))  # type: ignore[union-attr]
        flag = col.boxes_overlap(a, b)  # type: ignore[arg-type]
        if sampled:
            assert flag
        elif flag:
            assert col.distance(a, b).distance > -np.max(a.size) / 20 * np.sqrt(3)  # type: ignore[union-attr]
        both += sampled
        assert col.boxes_overlap(b, a) == flag  # type: ignore[arg-type]
    assert 30 <= both <= 120


def test_boxes_face_to_face_touching_do_not_overlap_and_a_hair_closer_do() -> None:
    a = Box(trans(), [1.0, 1.0, 1.0])
    assert not col.boxes_overlap(a, Box(trans(1.0), [1.0, 1.0, 1.0]))
    assert col.boxes_overlap(a, Box(trans(1.0 - 1e-9), [1.0, 1.0, 1.0]))
    assert not col.boxes_overlap(a, Box(homogeneous(rot_axis([1, 1, 1], 0.7), [0.5 + np.sqrt(3) / 2 + 1e-6, 0, 0]), [1.0, 1.0, 1.0]))


def test_edge_edge_separation_needs_a_cross_product_axis() -> None:
    """Two cubes rotated 45° about x and y, edges crossing above each other: no face axis separates them."""
    a = Box(homogeneous(rot_axis([1, 0, 0], np.pi / 4)), [1.0, 1.0, 1.0])
    gap = 0.01
    b = Box(homogeneous(rot_axis([0, 1, 0], np.pi / 4), [0, 0, np.sqrt(2) + gap]), [1.0, 1.0, 1.0])
    assert not col.boxes_overlap(a, b)
    assert col.distance(a, b).distance == pytest.approx(gap, abs=TOL)


def test_in_collision_is_distance_below_the_margin() -> None:
    a = Sphere(trans(), 1.0)
    assert not col.in_collision(a, Sphere(trans(2.0), 1.0))
    assert col.in_collision(a, Sphere(trans(2.0), 1.0), margin=1e-6)
    assert col.in_collision(a, Sphere(trans(1.9), 1.0))
    assert not col.in_collision(a, Sphere(trans(1.9), 1.0), margin=-0.2)
    assert col.in_collision(Box(trans(), [1.0, 1.0, 1.0]), Box(trans(0.9), [1.0, 1.0, 1.0]))
    assert not col.in_collision(Box(trans(), [1.0, 1.0, 1.0]), Box(trans(1.1), [1.0, 1.0, 1.0]))
    assert col.in_collision(Box(trans(), [1.0, 1.0, 1.0]), Box(trans(1.1), [1.0, 1.0, 1.0]), margin=0.2)
    assert col.in_collision(Cylinder(trans(), 0.5, 1.0), Box(trans(0.5), [1.0, 1.0, 1.0]))


def test_shapes_refuse_a_bad_pose_or_size() -> None:
    with pytest.raises(ValueError, match="X_WS"):
        Sphere(np.eye(3), 1.0)
    with pytest.raises(ValueError, match="size"):
        Box(np.eye(4), [1.0, 1.0])
    with pytest.raises(ValueError, match="radius"):
        Capsule(np.eye(4), -0.1, 1.0)
    with pytest.raises(ValueError, match="half-space"):
        col.distance(HalfSpace(np.eye(4)), HalfSpace(trans(0, 0, 1.0)))


# ---- coal, the library the service uses --------------------------------------------------------------------------


def to_coal(shape: col.Shape) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
    """Our shape as coal's: Capsule/Cylinder take the full length, Box the full sides; HalfSpace(n, d) is n·x ≤ d."""
    tf = coal.Transform3s(shape.X_WS[:3, :3], shape.X_WS[:3, 3])
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius), tf
    if isinstance(shape, Capsule):
        return coal.Capsule(shape.radius, shape.length), tf
    if isinstance(shape, Cylinder):
        return coal.Cylinder(shape.radius, shape.length), tf
    if isinstance(shape, Box):
        return coal.Box(*shape.size), tf
    return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0), tf


def coal_distance(a: col.Shape, b: col.Shape) -> Contact:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.gjk_tolerance = 1e-12
    req.epa_tolerance = 1e-10
    d = coal.distance(*to_coal(a), *to_coal(b), req, res)
    return Contact(d, np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2()), np.array(res.normal))


@pytest.mark.parametrize(("kind_a", "kind_b"), all_pairs())
def test_coal_agrees_on_separated_pairs(kind_a: str, kind_b: str) -> None:
    """Distance, normal (from a to b in both) and, where the closest points are unique, the points."""
    rng = np.random.default_rng(51)
    done = 0
    for _ in range(100):
        a, b = random_shape(kind_a, rng, 1.5), random_shape(kind_b, rng, 1.5)
        if col.in_collision(a, b, margin=1e-2):
            continue
        ours = col.distance(a, b)
        theirs = coal_distance(a, b)
        assert theirs.distance == pytest.approx(ours.distance, abs=1e-8)
        np.testing.assert_allclose(theirs.point_b - theirs.point_a, theirs.distance * theirs.normal, atol=1e-7)
        if "box" not in (kind_a, kind_b) and kind_b != "halfspace":
            np.testing.assert_allclose(theirs.normal, ours.normal, atol=1e-5)
            np.testing.assert_allclose(theirs.point_a, ours.point_a, atol=1e-5)
            np.testing.assert_allclose(theirs.point_b, ours.point_b, atol=1e-5)
        done += 1
    assert done >= 20


@pytest.mark.parametrize(
    ("kind_a", "kind_b"),
    [("sphere", "sphere"), ("sphere", "capsule"), ("capsule", "capsule"), ("sphere", "box"), ("capsule", "box"), ("box", "box")]
    + [(k, "halfspace") for k in KINDS],
)
def test_coal_agrees_on_penetration_depth_and_direction(kind_a: str, kind_b: str) -> None:
    """coal's negative distance is our −depth and its normal points from a to b too (its EPA to 1e-10 here)."""
    rng = np.random.default_rng(61)
    done = 0
    for _ in range(60):
        a, b = random_shape(kind_a, rng, 0.3), random_shape(kind_b, rng, 0.3)
        ours = col.distance(a, b)
        if ours.distance > -1e-2:
            continue
        theirs = coal_distance(a, b)
        assert theirs.distance == pytest.approx(ours.distance, abs=1e-6)
        if kind_b == "halfspace":
            np.testing.assert_allclose(theirs.normal, ours.normal, atol=1e-9)
        else:  # coal's normal may be another direction of the same depth (a tie); it must attain the depth
            assert projection_overlap(a, b, theirs.normal) == pytest.approx(-ours.distance, abs=1e-6)
        np.testing.assert_allclose(theirs.point_b - theirs.point_a, theirs.distance * theirs.normal, atol=1e-6)
        done += 1
    assert done >= 10


@pytest.mark.parametrize(("kind_a", "kind_b"), [("capsule", "cylinder"), ("cylinder", "cylinder"), ("cylinder", "box")])
def test_coal_agrees_on_cylinder_penetration_or_answers_a_deeper_one(kind_a: str, kind_b: str) -> None:
    """coal's EPA on curved shapes: mostly the same depth (to 1e-6), never a shallower one than ours (ours is attained
    and checked against a dense sample of directions above); on a few of these coal 3.0 answers a deeper one, or fails
    outright (−DBL_MAX)."""
    rng = np.random.default_rng(61)
    done = agreed = 0
    for _ in range(60):
        a, b = random_shape(kind_a, rng, 0.3), random_shape(kind_b, rng, 0.3)
        ours = col.distance(a, b)
        if ours.distance > -1e-2:
            continue
        theirs = coal_distance(a, b)
        assert theirs.distance <= ours.distance + 1e-6
        agreed += abs(theirs.distance - ours.distance) <= 1e-6
        done += 1
    assert done >= 40 and agreed >= 0.85 * done


def test_coal_agrees_on_sphere_cylinder_penetration_while_the_centre_is_outside() -> None:
    rng = np.random.default_rng(62)
    done = 0
    for _ in range(200):
        a, b = random_shape("sphere", rng, 0.6), random_shape("cylinder", rng, 0.6)
        ours = col.distance(a, b)
        if ours.distance > -1e-2 or sdf(b, a.X_WS[:3, 3]) < 0:
            continue
        theirs = coal_distance(a, b)
        assert theirs.distance == pytest.approx(ours.distance, abs=1e-9)
        np.testing.assert_allclose(theirs.normal, ours.normal, atol=1e-9)
        done += 1
    assert done >= 20


def test_a_sphere_centred_in_a_cylinder_leaves_by_the_nearer_of_side_and_cap_never_deeper_than_coal() -> None:
    """Centre 0.05 m below the top cap and 0.7 m inside the side: the cap is nearer (depth 0.55). coal 3.0.3 exits
    radially whatever the caps (its −1.2 here), so only ours ≤ coal's depth is asserted, and ours is the minimum
    over sampled directions."""
    a, b = Sphere(trans(0.3, 0, 0.95), 0.5), Cylinder(trans(), 1.0, 2.0)
    assert_contact(col.distance(a, b), -0.55, [0.3, 0, 0.45], [0.3, 0, 1.0], [0, 0, -1])
    assert coal_distance(a, b).distance <= -0.55 + 1e-9
    rng = np.random.default_rng(63)
    U = rng.normal(size=(400, 3))
    done = 0
    for _ in range(40):
        a, b = random_shape("sphere", rng, 0.3), random_shape("cylinder", rng, 0.3)
        ours = col.distance(a, b)
        if ours.distance > -1e-2:
            continue
        assert coal_distance(a, b).distance <= ours.distance + 1e-9
        assert projection_overlap(a, b, ours.normal) == pytest.approx(-ours.distance, abs=TOL)
        assert min(projection_overlap(a, b, u / np.linalg.norm(u)) for u in U) >= -ours.distance - TOL
        done += 1
    assert done >= 5
