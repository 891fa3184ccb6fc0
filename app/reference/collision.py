"""Signed distances and closest points between convex primitives (Ericson, *Real-Time Collision Detection*, ch. 5;
Gilbert, Johnson & Keerthi 1988 for GJK).

Every shape is posed in the world by ``X_WS`` (4×4, ᵂT_S) and sized in metres:

- ``Sphere(X_WS, radius)``: centred on S's origin.
- ``Capsule(X_WS, radius, length)``: the points within ``radius`` of the segment from −length/2 to +length/2 on z_S.
- ``Cylinder(X_WS, radius, length)``: axis z_S, centred, flat caps at z = ±length/2 in S.
- ``Box(X_WS, size)``: full edge lengths [x, y, z] along S's axes, centred.
- ``HalfSpace(X_WS)``: the points with z ≤ 0 in S (below S's xy plane); its outward normal is +z_S.

``distance(a, b)`` gives a :class:`Contact`, in world coordinates:

- ``distance`` is signed: > 0 apart, 0 touching, < 0 the penetration depth negated;
- ``point_a`` lies on a's surface and ``point_b`` on b's, with point_b − point_a = distance·normal;
- ``normal`` is the unit vector from a towards b: apart, (point_b − point_a)/distance; overlapping, translating b by
  −distance·normal makes the shapes touch (the smallest such translation: the penetration depth is exact).

``distance(b, a)`` is the mirror image of ``distance(a, b)`` (points swapped, normal negated): each pair is computed in
one order. Where a direction is undefined (coincident centres, crossing axes) any valid one is returned.

How each pair is computed:

- closed forms: sphere–sphere; sphere–capsule and capsule–capsule (segment–segment closest points, §5.1.9, then
  the radii); sphere–box (closest point on an OBB, §5.1.3; a centre inside leaves by the nearest face); sphere–cylinder
  (the same, radially and axially); every shape–half-space (the shape's support point along the inward normal).
- capsule–box: segment–box closest points (the two endpoints against the box, the segment against its 12 edges).
  When the segment itself enters the box, the depth is the smallest interval overlap over the separating axes (the
  box's axes and box axis × capsule axis, which include every face normal of the Minkowski difference, so it is exact)
  and the points are those of the same test with b translated to touching.
- box–box: :func:`boxes_overlap`, the separating axis test on 15 axes (§4.4.1). Apart, GJK; overlapping, the depth
  and normal of the smallest overlap (exact, as above) and the points by GJK with b translated to touching.
- cylinder–box, cylinder–cylinder: GJK on :func:`support`; capsule–cylinder: GJK from the capsule's segment, less
  the radius (exact penetration while the segment stays outside the cylinder). When GJK finds the bodies (segment)
  within ``GJK_TOUCH`` of each other, :class:`PenetrationNotImplemented` is raised: no EPA here. GJK stops within
  1e-12 m of the distance; on a curved surface its points and normal are good to about √1e-12 ≈ 1e-6.

``in_collision(a, b, margin)`` is ``distance(a, b).distance < margin`` (box–box at margin 0: :func:`boxes_overlap`;
a GJK pair found overlapping collides for any margin ≥ 0). Half-space against half-space raises ``ValueError``.
Poses are trusted to be rigid (orthonormal rotation); only their shape and finiteness are checked.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from itertools import combinations
from typing import Any

import numpy as np

EPS = 1e-12  # m: a closest-point direction shorter than this is taken as undefined
GJK_TOUCH = 1e-10  # m: GJK closer than this reports the shapes as overlapping


class PenetrationNotImplemented(NotImplementedError):
    """The shapes overlap and this pair has no penetration depth here (GJK only measures shapes apart)."""


def _check(shape: Any, sizes: tuple[str, ...]) -> None:
    """Copy the pose and sizes into read-only float arrays, refusing a pose that is not 4×4 or a negative size."""
    name = type(shape).__name__
    X = np.array(shape.X_WS, dtype=float)
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise ValueError(f"{name}.X_WS must be a finite 4×4 pose, got shape {X.shape}")
    X.setflags(write=False)
    object.__setattr__(shape, "X_WS", X)
    for field in sizes:
        v = np.array(getattr(shape, field), dtype=float)
        if (field == "size" and v.shape != (3,)) or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError(f"{name}.{field} must be finite and ≥ 0 (size: shape (3,)), got {v}")
        v.setflags(write=False)
        object.__setattr__(shape, field, v if field == "size" else float(v))


@dataclass(frozen=True, eq=False)
class Sphere:
    """A ball of ``radius`` m centred on S's origin."""

    X_WS: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        _check(self, ("radius",))


@dataclass(frozen=True, eq=False)
class Capsule:
    """The points within ``radius`` m of the segment z_S·[−length/2, +length/2]."""

    X_WS: np.ndarray
    radius: float
    length: float

    def __post_init__(self) -> None:
        _check(self, ("radius", "length"))


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A solid cylinder of ``radius`` m about z_S, from z = −length/2 to +length/2 in S."""

    X_WS: np.ndarray
    radius: float
    length: float

    def __post_init__(self) -> None:
        _check(self, ("radius", "length"))


@dataclass(frozen=True, eq=False)
class Box:
    """A box centred on S's origin with full edge lengths ``size`` = [x, y, z] m along S's axes."""

    X_WS: np.ndarray
    size: np.ndarray

    def __post_init__(self) -> None:
        _check(self, ("size",))


@dataclass(frozen=True, eq=False)
class HalfSpace:
    """The points with z ≤ 0 in S; outward normal +z_S."""

    X_WS: np.ndarray

    def __post_init__(self) -> None:
        _check(self, ())


Shape = Sphere | Capsule | Cylinder | Box | HalfSpace


@dataclass(frozen=True, eq=False)
class Contact:
    """Signed distance (m), a point on each surface (world, m) and the unit normal from a to b (world axes)."""

    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "distance", float(self.distance) + 0.0)  # a Python float, and touching is +0.0


def support(shape: Shape, d_W: np.ndarray) -> np.ndarray:
    """A point of ``shape`` farthest along ``d_W`` (world axes), i.e. argmax over x in the shape of d_W·x, in world m."""
    R, o = shape.X_WS[:3, :3], shape.X_WS[:3, 3]
    d = np.asarray(d_W, dtype=float)
    d_S = R.T @ d
    n = np.linalg.norm(d)
    unit = d / n if n > 0 else np.zeros(3)
    if isinstance(shape, Sphere):
        return o + shape.radius * unit
    if isinstance(shape, Capsule):
        return o + np.copysign(shape.length / 2, d_S[2]) * R[:, 2] + shape.radius * unit
    if isinstance(shape, Cylinder):
        rho = np.hypot(d_S[0], d_S[1])
        radial_S = np.array([d_S[0], d_S[1], 0.0]) * (shape.radius / rho) if rho > 0 else np.zeros(3)
        return o + R @ (radial_S + np.array([0.0, 0.0, np.copysign(shape.length / 2, d_S[2])]))
    if isinstance(shape, Box):
        return o + R @ np.where(d_S >= 0, shape.size / 2, -shape.size / 2)
    raise ValueError("a half-space is unbounded: it has no support point")


def closest_points_on_segments(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points c1 on [p1, q1] and c2 on [p2, q2] (Ericson §5.1.9); parallel segments get one valid pair."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    if a <= EPS**2 and e <= EPS**2:
        return p1.copy(), p2.copy()
    if a <= EPS**2:
        s, t = 0.0, float(np.clip(f / e, 0.0, 1.0))
    else:
        c = d1 @ r
        if e <= EPS**2:
            s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
        else:
            b = d1 @ d2
            denom = a * e - b * b  # ≥ 0; 0 for parallel segments, where any s works
            s = float(np.clip((b * f - c * e) / denom, 0.0, 1.0)) if denom > 0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
            elif t > 1.0:
                s, t = float(np.clip((b - c) / a, 0.0, 1.0)), 1.0
    return p1 + s * d1, p2 + t * d2


def closest_point_on_box(box: Box, p_W: np.ndarray) -> np.ndarray:
    """The point of the solid box nearest ``p_W`` (world m): clamp in the box's frame (Ericson §5.1.3)."""
    R, o = box.X_WS[:3, :3], box.X_WS[:3, 3]
    h = box.size / 2
    return o + R @ np.clip(R.T @ (p_W - o), -h, h)


def _segment(c: Capsule) -> tuple[np.ndarray, np.ndarray]:
    """The capsule's core segment endpoints, world m."""
    half = c.length / 2 * c.X_WS[:3, 2]
    return c.X_WS[:3, 3] - half, c.X_WS[:3, 3] + half


def _perpendicular(u: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``u`` (+x when u is 0)."""
    if np.linalg.norm(u) == 0:
        return np.array([1.0, 0.0, 0.0])
    v = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
    return v / np.linalg.norm(v)


def _rounded(core_a: np.ndarray, core_b: np.ndarray, r_a: float, r_b: float, fallback: np.ndarray) -> Contact:
    """Contact of two shapes that are the closest core points ``core_a``, ``core_b`` grown by radii r_a and r_b."""
    v = core_b - core_a
    gap = float(np.linalg.norm(v))
    n = v / gap if gap > EPS else fallback
    return Contact(gap - r_a - r_b, core_a + r_a * n, core_b - r_b * n, n)


def _sphere_sphere(a: Sphere, b: Sphere) -> Contact:
    return _rounded(a.X_WS[:3, 3], b.X_WS[:3, 3], a.radius, b.radius, np.array([0.0, 0.0, 1.0]))


def _sphere_capsule(a: Sphere, b: Capsule) -> Contact:
    c = a.X_WS[:3, 3]
    _, q = closest_points_on_segments(c, c, *_segment(b))
    return _rounded(c, q, a.radius, b.radius, _perpendicular(b.X_WS[:3, 2]))


def _capsule_capsule(a: Capsule, b: Capsule) -> Contact:
    c_a, c_b = closest_points_on_segments(*_segment(a), *_segment(b))
    u = np.cross(a.X_WS[:3, 2], b.X_WS[:3, 2])  # crossing segments separate fastest along both axes' normal
    fallback = u / np.linalg.norm(u) if np.linalg.norm(u) > EPS else _perpendicular(a.X_WS[:3, 2])
    return _rounded(c_a, c_b, a.radius, b.radius, fallback)


def _inside_exit(c: np.ndarray, r: float, depth: float, outward: np.ndarray) -> Contact:
    """A sphere (centre c, radius r) whose centre is ``depth`` inside b, nearest leaving along b's ``outward`` normal."""
    n = -outward  # b moves against its outward normal to let the centre out
    return Contact(-(r + depth), c + r * n, c + depth * outward, n)


def _sphere_box(a: Sphere, b: Box) -> Contact:
    c, R, o, h = a.X_WS[:3, 3], b.X_WS[:3, :3], b.X_WS[:3, 3], b.size / 2
    p = R.T @ (c - o)
    if np.any(np.abs(p) > h):
        i = int(np.argmax(np.abs(p) - h))  # fallback normal: against the face the centre is farthest beyond
        return _rounded(c, closest_point_on_box(b, c), a.radius, 0.0, -np.copysign(1.0, p[i]) * R[:, i])
    i = int(np.argmin(h - np.abs(p)))
    return _inside_exit(c, a.radius, h[i] - abs(p[i]), np.copysign(1.0, p[i]) * R[:, i])


def _sphere_cylinder(a: Sphere, b: Cylinder) -> Contact:
    c, R, o, h = a.X_WS[:3, 3], b.X_WS[:3, :3], b.X_WS[:3, 3], b.length / 2
    p = R.T @ (c - o)
    rho = float(np.hypot(p[0], p[1]))
    e_S = np.array([p[0] / rho, p[1] / rho, 0.0]) if rho > 0 else np.array([1.0, 0.0, 0.0])
    if rho > b.radius or abs(p[2]) > h:
        q_S = min(rho, b.radius) * e_S + np.array([0.0, 0.0, np.clip(p[2], -h, h)])
        fallback = -R @ e_S if rho - b.radius > abs(p[2]) - h else -np.copysign(1.0, p[2]) * R[:, 2]
        return _rounded(c, o + R @ q_S, a.radius, 0.0, fallback)
    if b.radius - rho <= h - abs(p[2]):
        return _inside_exit(c, a.radius, b.radius - rho, R @ e_S)
    return _inside_exit(c, a.radius, h - abs(p[2]), np.copysign(1.0, p[2]) * R[:, 2])


def _box_vertices(b: Box) -> np.ndarray:
    """The 8 corners (world m), corner k at signs (−1)^bit of k along x, y, z."""
    signs = np.array([[1 if k & 1 else -1, 1 if k & 2 else -1, 1 if k & 4 else -1] for k in range(8)])
    return b.X_WS[:3, 3] + (signs * (b.size / 2)) @ b.X_WS[:3, :3].T


_BOX_EDGES = [(k, k | bit) for k in range(8) for bit in (1, 2, 4) if not k & bit]


def _segment_box(p: np.ndarray, q: np.ndarray, b: Box) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of a segment apart from a box: the endpoints against the box, the segment against its 12 edges."""
    V = _box_vertices(b)
    pairs = [(x, closest_point_on_box(b, x)) for x in (p, q)]
    pairs += [closest_points_on_segments(p, q, V[i], V[j]) for i, j in _BOX_EDGES]
    return min(pairs, key=lambda pair: float(np.linalg.norm(pair[1] - pair[0])))


def _sat(X_WA: np.ndarray, h_A: np.ndarray, X_WB: np.ndarray, h_B: np.ndarray) -> tuple[float, np.ndarray]:
    """Smallest interval overlap of two boxes (half-sizes h) over the 15 SAT axes, and its axis oriented from A to B.

    Negative: a separating axis. Cross products of (near-)parallel edges, shorter than 1e-9, are skipped.
    """
    A, B, t = X_WA[:3, :3], X_WB[:3, :3], X_WB[:3, 3] - X_WA[:3, 3]
    axes = [A[:, i] for i in range(3)] + [B[:, j] for j in range(3)]
    axes += [np.cross(A[:, i], B[:, j]) for i in range(3) for j in range(3)]
    best, best_axis = np.inf, A[:, 0]
    for L in axes:
        n = np.linalg.norm(L)
        if n < 1e-9:
            continue
        L = L / n
        s = L @ t
        overlap = h_A @ np.abs(A.T @ L) + h_B @ np.abs(B.T @ L) - abs(s)
        if overlap < best:
            best, best_axis = overlap, (L if s >= 0 else -L)
    return float(best), best_axis


def _translated(b: Any, t_W: np.ndarray) -> Any:
    """The same shape moved by t_W (world m)."""
    X = b.X_WS.copy()
    X[:3, 3] += t_W
    return type(b)(X, *(getattr(b, f.name) for f in fields(b)[1:]))


def _capsule_box(a: Capsule, b: Box) -> Contact:
    p, q = _segment(a)
    overlap, n = _sat(a.X_WS, np.array([0.0, 0.0, a.length / 2]), b.X_WS, b.size / 2)
    if overlap < 0:  # the segment is apart from the box
        c_a, c_b = _segment_box(p, q, b)
        return _rounded(c_a, c_b, a.radius, 0.0, n)
    depth = overlap + a.radius
    c_a, c_b = _segment_box(p, q, _translated(b, depth * n))
    return Contact(-depth, c_a + a.radius * n, c_b - depth * n, n)


def _closest_in_simplex(W: np.ndarray) -> tuple[tuple[int, ...], np.ndarray]:
    """The face of conv(W) (≤ 4 points) nearest the origin: its point indices and barycentric weights."""
    best: tuple[float, tuple[int, ...], np.ndarray] = (np.inf, (0,), np.ones(1))
    for k in range(1, len(W) + 1):
        for idx in combinations(range(len(W)), k):
            P = W[list(idx)]
            lam = np.ones(1)
            if k > 1:
                E = P[1:] - P[0]
                mu = np.linalg.lstsq(E @ E.T, -E @ P[0], rcond=None)[0]
                lam = np.concatenate([[1.0 - mu.sum()], mu])
            if lam.min() < -1e-12:
                continue
            dist = float(np.linalg.norm(lam @ P))
            if dist < best[0] - 1e-15:
                best = (dist, idx, lam)
    return best[1], best[2]


def _gjk(a: Shape, b: Shape, max_iter: int = 200) -> tuple[float, np.ndarray, np.ndarray]:
    """GJK on the Minkowski difference b − a: the distance and closest points (point_a, point_b), world m.

    Stops when the gap |v|² − v·w is below 1e-12·|v|, which bounds the distance's error by 1e-12 m, or on no progress.
    """
    v = b.X_WS[:3, 3] - a.X_WS[:3, 3]
    if np.linalg.norm(v) == 0:
        v = np.array([1.0, 0.0, 0.0])
    P_a: list[np.ndarray] = []
    P_b: list[np.ndarray] = []
    lam = np.ones(1)
    for _ in range(max_iter):
        s_a, s_b = support(a, v), support(b, -v)
        w = s_b - s_a
        repeated = any(np.array_equal(w, y - x) for x, y in zip(P_a, P_b, strict=True))
        if P_a and (repeated or v @ v - v @ w <= 1e-12 * np.sqrt(v @ v)):
            break
        W = np.array(P_b + [s_b]) - np.array(P_a + [s_a])
        idx, lam_new = _closest_in_simplex(W)
        v_new = lam_new @ W[list(idx)]
        if P_a and v_new @ v_new >= v @ v:  # no progress in floating point
            break
        P_a, P_b = [(P_a + [s_a])[i] for i in idx], [(P_b + [s_b])[i] for i in idx]
        lam, v = lam_new, v_new
        if np.linalg.norm(v) <= EPS:
            break
    point_a, point_b = lam @ np.array(P_a), lam @ np.array(P_b)
    return float(np.linalg.norm(point_b - point_a)), point_a, point_b


def gjk_distance(a: Shape, b: Shape) -> Contact:
    """Distance and closest points of two bounded convex shapes apart, by GJK; raises PenetrationNotImplemented if not."""
    dist, point_a, point_b = _gjk(a, b)
    if dist <= GJK_TOUCH:
        raise PenetrationNotImplemented(f"{type(a).__name__} and {type(b).__name__} overlap: GJK gives no depth")
    return Contact(dist, point_a, point_b, (point_b - point_a) / dist)


def _capsule_cylinder(a: Capsule, b: Cylinder) -> Contact:
    dist, c_a, c_b = _gjk(Capsule(a.X_WS, 0.0, a.length), b)
    if dist <= GJK_TOUCH:
        raise PenetrationNotImplemented("the capsule's segment enters the cylinder: GJK gives no depth")
    return _rounded(c_a, c_b, a.radius, 0.0, (c_b - c_a) / dist)


def _box_box(a: Box, b: Box) -> Contact:
    overlap, n = _sat(a.X_WS, a.size / 2, b.X_WS, b.size / 2)
    if overlap < 0:
        dist, point_a, point_b = _gjk(a, b)
        return _rounded(point_a, point_b, 0.0, 0.0, n)
    _, point_a, point_b = _gjk(a, _translated(b, overlap * n))
    return Contact(-overlap, point_a, point_b - overlap * n, n)


def _to_halfspace(a: Shape, b: HalfSpace) -> Contact:
    n, o = b.X_WS[:3, 2], b.X_WS[:3, 3]
    point_a = support(a, -n)  # a's deepest point along the half-space's inward normal
    d = float((point_a - o) @ n)
    return Contact(d, point_a, point_a - d * n, -n)


_RANK = {Sphere: 0, Capsule: 1, Cylinder: 2, Box: 3, HalfSpace: 4}
_PAIRS: dict[tuple[type, type], Callable[[Any, Any], Contact]] = {
    (Sphere, Sphere): _sphere_sphere,
    (Sphere, Capsule): _sphere_capsule,
    (Sphere, Cylinder): _sphere_cylinder,
    (Sphere, Box): _sphere_box,
    (Capsule, Capsule): _capsule_capsule,
    (Capsule, Cylinder): _capsule_cylinder,
    (Capsule, Box): _capsule_box,
    (Cylinder, Cylinder): gjk_distance,
    (Cylinder, Box): gjk_distance,
    (Box, Box): _box_box,
}


def _key(s: Shape) -> tuple[float, ...]:
    """Orders two shapes of one kind, so that each unordered pair is computed one way."""
    return tuple(np.concatenate([np.ravel(getattr(s, f.name)) for f in fields(s)]))


def mirror(c: Contact) -> Contact:
    """The same contact seen from b: points swapped, normal negated."""
    return Contact(c.distance, c.point_b, c.point_a, -c.normal)


def distance(a: Shape, b: Shape) -> Contact:
    """Signed distance, a point on each surface and the normal from a to b (world, m; module docstring)."""
    if _RANK[type(a)] > _RANK[type(b)] or (type(a) is type(b) and _key(a) > _key(b)):
        return mirror(distance(b, a))
    if isinstance(b, HalfSpace):
        if isinstance(a, HalfSpace):
            raise ValueError("half-space against half-space has no distance")
        return _to_halfspace(a, b)
    return _PAIRS[type(a), type(b)](a, b)


def boxes_overlap(a: Box, b: Box) -> bool:
    """True when the boxes share interior points, by the separating axis test on 15 axes (touching is False)."""
    return _sat(a.X_WS, a.size / 2, b.X_WS, b.size / 2)[0] > 0


def in_collision(a: Shape, b: Shape, margin: float = 0.0) -> bool:
    """distance(a, b) < margin; box–box with margin 0 by SAT; a GJK pair found overlapping counts when margin ≥ 0."""
    if margin == 0.0 and isinstance(a, Box) and isinstance(b, Box):
        return boxes_overlap(a, b)
    try:
        return distance(a, b).distance < margin
    except PenetrationNotImplemented:
        if margin >= 0:
            return True
        raise
