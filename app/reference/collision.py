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
  the radius (exact penetration while the segment stays outside the cylinder). GJK stops within 1e-12 m of the
  distance; on a curved surface its points and normal are good to about √1e-12 ≈ 1e-6. When GJK finds the bodies
  (the segment) within ``GJK_TOUCH`` of each other, :func:`penetration` measures the depth from the shapes' support
  functions instead of an EPA: the least separation over directions, searched, good to about 1e-10 m.

``in_collision(a, b, margin)`` is ``distance(a, b).distance < margin`` (box–box at margin 0: :func:`boxes_overlap`). Half-space against half-space raises ``ValueError``.
Poses are trusted to be rigid (orthonormal rotation); only their shape and finiteness are checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from itertools import combinations
from typing import Any

import numpy as np

EPS = 1e-12  # m: a closest-point direction shorter than this is taken as undefined
GJK_TOUCH = 1e-10  # m: GJK closer than this reports the shapes as overlapping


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
    """Distance and closest points of two bounded convex shapes: by GJK apart, by :func:`penetration` overlapping."""
    dist, point_a, point_b = _gjk(a, b)
    if dist <= GJK_TOUCH:
        return penetration(a, b)
    return Contact(dist, point_a, point_b, (point_b - point_a) / dist)


def _capsule_cylinder(a: Capsule, b: Cylinder) -> Contact:
    dist, c_a, c_b = _gjk(Capsule(a.X_WS, 0.0, a.length), b)
    if dist <= GJK_TOUCH:
        return penetration(a, b)
    return _rounded(c_a, c_b, a.radius, 0.0, (c_b - c_a) / dist)


def support_values(shape: Shape, D: np.ndarray) -> np.ndarray:
    """h(d) = max over x in ``shape`` of d·x for each row d of ``D`` (k, 3), world m: the closed forms of the
    support function (centre term plus the radius, half-length and half-size terms along the shape's own axes)."""
    R, o = shape.X_WS[:3, :3], shape.X_WS[:3, 3]
    D_S = D @ R  # the directions in the shape's axes
    h = D @ o
    norm = np.linalg.norm(D, axis=1)
    if isinstance(shape, Sphere):
        return h + shape.radius * norm
    if isinstance(shape, Capsule):
        return h + shape.length / 2 * np.abs(D_S[:, 2]) + shape.radius * norm
    if isinstance(shape, Cylinder):
        return h + shape.length / 2 * np.abs(D_S[:, 2]) + shape.radius * np.hypot(D_S[:, 0], D_S[:, 1])
    if isinstance(shape, Box):
        return h + np.abs(D_S) @ (shape.size / 2)
    raise ValueError("a half-space is unbounded: it has no support point")


def penetration(a: Shape, b: Shape) -> Contact:
    """The penetration of two overlapping bounded convex shapes: depth = min over unit n of h_a(n) + h_b(−n).

    Moving b by s·n clears a once b's lowest point along n, −h_b(−n), passes a's highest, h_a(n): s = h_a(n) + h_b(−n),
    so the least such s over directions is the depth (the distance from the origin to the boundary of the Minkowski
    difference b − a) and its n the normal, from a to b. The function is sampled at ``PENETRATION_DIRECTIONS``
    directions spread evenly on the sphere, and refined by Nelder–Mead on the tangent plane from each of the sample's
    local minima (one start per basin) and from both shapes' axes and the line of centres (the function has kinks where a box face or a cylinder cap takes over,
    which a derivative-free search crosses); the depth is good to about 1e-12 m. The points are GJK's between a and b
    moved by depth·n (touching), b's moved back: each on its surface, point_b − point_a = −depth·n.
    """
    f = _separation(a, b)
    centres = b.X_WS[:3, 3] - a.X_WS[:3, 3]
    axes = np.concatenate([a.X_WS[:3, :3].T, b.X_WS[:3, :3].T, centres[None] if centres @ centres > 0 else np.zeros((0, 3))])
    candidates = np.concatenate([_SPHERE, axes, -axes])
    candidates /= np.linalg.norm(candidates, axis=1, keepdims=True)
    values = f(candidates)
    grid = values[: len(_SPHERE)]
    basins = np.flatnonzero(grid <= grid[_NEIGHBOURS].min(axis=1))  # the grid's local minima: one per basin
    axis_rows = len(_SPHERE) + np.argsort(values[len(_SPHERE) :])[:PENETRATION_AXIS_STARTS]
    starts = np.concatenate([basins[np.argsort(grid[basins])[:PENETRATION_BASIN_STARTS]], axis_rows])
    best = min((_refine(f, candidates[k]) for k in starts), key=lambda r: r[0])
    depth, n = best
    _, point_a, point_b = _gjk(a, _translated(b, depth * n))
    return Contact(-depth, point_a, point_b - depth * n, n)


PENETRATION_DIRECTIONS = 2000  # evenly spread (a Fibonacci sphere): 0.08 rad apart
PENETRATION_BASIN_STARTS = 5  # the lowest local minima of the sample refined
PENETRATION_AXIS_STARTS = 3  # and the lowest of the shapes' axes and line of centres (where faces and caps meet)


def _fibonacci_sphere(k: int) -> np.ndarray:
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    phi = np.pi * (1 + 5**0.5) * i
    rho = np.sqrt(1 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


_SPHERE = _fibonacci_sphere(PENETRATION_DIRECTIONS)
_NEIGHBOURS = np.argsort(-(_SPHERE @ _SPHERE.T), axis=1)[:, 1:9]  # each direction's 8 nearest others


def _separation(a: Shape, b: Shape) -> Callable[[np.ndarray], np.ndarray]:
    """s(n) = h_a(n) + h_b(−n) for unit rows n."""
    return lambda N: support_values(a, N) + support_values(b, -N)


def _refine(f: Callable[[np.ndarray], np.ndarray], n0: np.ndarray, step: float = 0.05, iterations: int = 400) -> tuple[float, np.ndarray]:
    """Nelder–Mead on (u, v) ↦ f(normalize(n0 + u·e1 + v·e2)): the least value found and its unit direction."""
    e1 = _perpendicular(n0)
    e2 = np.cross(n0, e1)

    def direction(uv: np.ndarray) -> np.ndarray:
        n = n0 + uv[0] * e1 + uv[1] * e2
        return n / math.sqrt(n @ n)

    def value(uv: np.ndarray) -> float:
        return float(f(direction(uv)[None])[0])

    simplex = np.array([[0.0, 0.0], [step, 0.0], [0.0, step]])
    values = np.array([value(p) for p in simplex])
    for _ in range(iterations):
        order = np.argsort(values)
        simplex, values = simplex[order], values[order]
        if np.abs(simplex[1:] - simplex[0]).max() <= 1e-10:  # rad: the value then within ~1e-10 m of the basin's least
            break
        centroid = simplex[:2].mean(axis=0)
        reflected = centroid + (centroid - simplex[2])
        fr = value(reflected)
        if fr < values[0]:
            expanded = centroid + 2 * (centroid - simplex[2])
            fe = value(expanded)
            simplex[2], values[2] = (expanded, fe) if fe < fr else (reflected, fr)
        elif fr < values[1]:
            simplex[2], values[2] = reflected, fr
        else:
            contracted = centroid + 0.5 * (simplex[2] - centroid)
            fc = value(contracted)
            if fc < values[2]:
                simplex[2], values[2] = contracted, fc
            else:  # shrink towards the best
                simplex[1:] = simplex[0] + 0.5 * (simplex[1:] - simplex[0])
                values[1:] = [value(p) for p in simplex[1:]]
    k = int(np.argmin(values))
    return float(values[k]), direction(simplex[k])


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
    """distance(a, b) < margin; box–box with margin 0 by SAT."""
    if margin == 0.0 and isinstance(a, Box) and isinstance(b, Box):
        return boxes_overlap(a, b)
    return distance(a, b).distance < margin
