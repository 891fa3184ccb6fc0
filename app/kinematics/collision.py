"""A robot's collision geometry and the checks on it, with Pinocchio's collision module (coal).

A robot's collision model is one ``pin.GeometryModel``: each shape of its source (a URDF ``<collision>``
element — box, sphere, cylinder or mesh — or a DH link's capsule), fixed to its link's frame, and the
self-collision pairs to check: every pair of shapes on bodies that move relative to each other, minus the
SRDF's disabled pairs where the robot has an SRDF (``pairs_from: "srdf"``), else minus the pairs of adjacent
bodies (a joint and its parent joint) and the pairs in collision in every one of :data:`SAMPLES` random
configurations (the MoveIt setup assistant's "adjacent" and "always in collision"; ``"adjacent+sampled"``).
It is built once per robot, on first use (:func:`collision_model`), with, where batches go to the compiled core,
its compiled self-collision checker (:class:`Checker`: src/collide.cpp), which :func:`check` uses for the
self-collision pairs: the same ``computeCollisions`` call per configuration, over the whole batch in C++ with the
GIL released and the batch split over threads, so the same flags as the Python loop, which stays the fallback
(``KINSERVE_CORE=numpy``, no compiled core, a model the checker cannot take) and computes obstacles and distances.

Every answer's conventions: names are link names (a URDF link, a DH table's ``linkI``) or obstacle names;
distances in metres, negative when two convex shapes overlap (minus the penetration depth; a triangle mesh has
no inside, so a mesh pair in contact reports 0); witness points in world coordinates; the normal is the unit
vector from the first shape towards the second (world axes), null where the pair touches and has none.
"""

from __future__ import annotations

import logging
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from ..errors import InvalidRobot, KinserveError, TooLarge
from . import core
from .jacobians import as_6xn
from .robot import Robot, data_bytes, model_copy_bytes

log = logging.getLogger("kinserve")

SAMPLES = 100  # random configurations in which a pair must collide to count as "always in collision"
SAMPLE_SEED = 20240101  # fixed, so every replica keeps the same pairs
GEOMETRY_DATA_POOL = 2  # idle pin.GeometryData kept per robot
GJK_TOLERANCE = 1e-12  # coal's default 1e-6 leaves a cylinder–box distance 2e-7 m long
KINDS = ("box", "sphere", "cylinder", "capsule", "mesh")
PAIR_BYTES = 2_000  # a pair's requests and results in one pin.GeometryData (and its pin.CollisionPair)
MESH_CACHE = 128  # mesh files kept read, per process
MESH_TRIANGLE_BYTES = 400  # a mesh's triangle in coal's BVH (vertices, triangle, OBBRSS nodes: 103 kB for 200)
CHECKER_POOL = 2  # idle pinocchio::Data + GeometryData the compiled checker keeps per robot
CHECKER_SAMPLES = 4  # configurations the compiled checker is compared with the Python loop on before it is used


@dataclass(frozen=True, eq=False)
class Shape:
    """One collision shape fixed to ``link``'s frame at ``X_LS`` (4×4, m).

    ``size``: a box's full lengths [x, y, z]; a sphere's (radius,); a cylinder's or capsule's (radius, length)
    along its z axis, centred; a mesh's ``mesh`` file is scaled by ``scale`` about its origin."""

    link: str
    kind: str
    size: tuple[float, ...]
    X_LS: np.ndarray
    mesh: Path | None = None
    uri: str | None = None  # the mesh as the source names it
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class CollisionSource:
    """What a robot's collision model is built from: its shapes and the SRDF's disabled link pairs (None: no
    SRDF), the most pairs it may check; ``unavailable`` says why the robot has no collision model (e.g. a mesh it was not given)."""

    shapes: tuple[Shape, ...] = ()
    disabled: tuple[tuple[str, str], ...] | None = None
    max_pairs: int = 10_000  # KINSERVE_MAX_COLLISION_PAIRS
    unavailable: str | None = None


@dataclass(frozen=True)
class Obstacle:
    """A shape of the request's scene: at ``X`` in the world, or relative to frame ``frame_id`` when attached."""

    name: str
    geometry: coal.CollisionGeometry
    X: np.ndarray
    frame_id: int | None = None
    holder_joint: int | None = None  # an attached obstacle is not checked against the bodies of this joint


@dataclass(frozen=True)
class Scene:
    """One request's planning scene and what to compute. ``fixed`` keeps, for the request's lifetime, the checks of
    the shapes that never move (on the robot's fixed base) against the obstacles fixed in the world, which every
    configuration shares (a base standing on a table top: 130 µs of ur5's 240 µs a check)."""

    obstacles: tuple[Obstacle, ...] = ()
    ignore: frozenset[frozenset[str]] = frozenset()
    self_check: bool = True
    margin: float = 0.0
    distance: bool = False
    fixed: dict[tuple[int, int], tuple[bool, coal.DistanceResult | None]] = field(default_factory=dict, compare=False, repr=False)


@dataclass(frozen=True)
class Contact:
    """The closest pair: names, signed distance (m), witness points on each (world) and the normal a → b."""

    a: str
    b: str
    distance: float
    points: np.ndarray  # (2, 3)
    normal: np.ndarray | None
    obstacle: int | None = None  # b is the scene's obstacle of this index (else a link, as a is)


@dataclass
class Outcome:
    """One configuration's answer: whether any checked pair is within ``margin``, which, and the closest pair."""

    in_collision: bool = False
    pairs: list[tuple[str, str]] = field(default_factory=list)
    closest: Contact | None = None


def geometry(kind: str, size: Sequence[float], mesh: Path | None = None, scale: Sequence[float] = (1.0, 1.0, 1.0)) -> coal.CollisionGeometry:
    """The coal shape of a kind and size (a ``halfspace`` is the side below its frame's xy plane)."""
    if kind == "box":
        return coal.Box(*map(float, size))
    if kind == "sphere":
        return coal.Sphere(float(size[0]))
    if kind == "cylinder":
        return coal.Cylinder(float(size[0]), float(size[1]))
    if kind == "capsule":
        return coal.Capsule(float(size[0]), float(size[1]))
    if kind == "halfspace":
        return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    assert kind == "mesh" and mesh is not None
    return _mesh(str(mesh), mesh.stat().st_mtime_ns, tuple(map(float, scale)))


@lru_cache(maxsize=MESH_CACHE)
def _mesh(path: str, mtime_ns: int, scale: tuple[float, ...]) -> coal.CollisionGeometry:
    """A mesh file read once per process and shared by the robots that name it (coal's BVH is never modified)."""
    return coal.MeshLoader().load(path, np.asarray(scale))


def convex_hull(shape: coal.CollisionGeometry) -> tuple[np.ndarray, np.ndarray] | None:
    """The convex hull of a mesh shape (qhull through coal's ``buildConvexHull``): its vertices (V, 3) in the
    shape's frame (m, the mesh's scale applied), a subset of the mesh's, and its triangles (F, 3), vertex indices
    counter-clockwise seen from outside (outward normals); None when qhull finds no hull (a flat mesh)."""
    mesh = shape.clone()  # the meshes are shared by every robot that names them: never change them
    try:
        mesh.buildConvexHull(True, "Qt")
    except (RuntimeError, ValueError):
        return None
    hull = mesh.convex
    if hull is None or hull.num_polygons == 0:
        return None
    V = np.array(hull.points(), dtype=float).reshape(-1, 3)
    F = np.array([[t[0], t[1], t[2]] for t in map(hull.polygons, range(hull.num_polygons))], dtype=np.int64)
    normals = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = np.einsum("ij,ij->i", normals, V[F[:, 0]] - V.mean(axis=0)) < 0  # the centroid is inside
    F[inward] = F[inward][:, ::-1]
    return V, F


def transform(X: np.ndarray | pin.SE3) -> coal.Transform3s:
    """A 4×4 pose (or ``pin.SE3``) as coal's transform."""
    if isinstance(X, pin.SE3):
        return coal.Transform3s(X.rotation, X.translation)
    return coal.Transform3s(np.ascontiguousarray(X[:3, :3]), np.ascontiguousarray(X[:3, 3]))


def samples(robot: Robot, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` joint configurations (n, dof) drawn uniformly within the joint limits (±π for a joint without)."""
    lower = np.array([j.lower if j.lower is not None else -np.pi for j in robot.joints])
    upper = np.array([j.upper if j.upper is not None else np.pi for j in robot.joints])
    return rng.uniform(lower, upper, size=(n, robot.dof))


@dataclass(frozen=True)
class Checker:
    """A robot's compiled self-collision checker (``_core.Collider``, src/collide.cpp: its own copies of the model and
    the ``pin.GeometryModel``, meshes included), what one configuration's checks cost on it (µs, measured when it is
    built: how many threads a batch gets) and its estimated resident bytes."""

    collider: Any
    check_us: float
    nbytes: int

    def run(self, qs: np.ndarray, active: np.ndarray, margin: float, first: bool) -> tuple[np.ndarray, np.ndarray]:
        """Self-collision at each Pinocchio configuration of ``qs`` (B, nq), the pairs of the mask ``active`` (P,)
        within ``margin``: whether any (B,) and which (B, P); with ``first``, only the first found is marked."""
        B, P = len(qs), len(active)
        hit, flags = np.empty(B, dtype=bool), np.empty((B, P), dtype=bool)
        self.collider.check(np.ascontiguousarray(qs, dtype=float), active, float(margin), first, hit, flags, core.collision_threads(B, self.check_us))
        return hit, flags


def geometry_data(geometry: pin.GeometryModel) -> pin.GeometryData:
    """A ``pin.GeometryData`` of ``geometry`` whose pair checks each start cold. Pinocchio's own warm-starts each
    pair's GJK from where its previous check ended (``enable_cached_gjk_guess``, the request's guess updated from
    each result), so a check near contact could answer differently after different configurations: a data's
    history, another request's or another thread's. Cold, a pair's flag is a function of its two placements
    and its request alone, as in the compiled checker (src/collide.cpp: the same setting), at the same cost."""
    gdata = pin.GeometryData(geometry)
    with warnings.catch_warnings():  # coal deprecates the flag for gjk_initial_guess, which is DefaultGuess already
        warnings.simplefilter("ignore", DeprecationWarning)
        for request in gdata.collisionRequests:
            request.enable_cached_gjk_guess = False
    return gdata


class CollisionModel:
    """A robot's collision shapes and self-collision pairs (``pin.GeometryModel``), with a pool of
    ``pin.GeometryData`` and, once built, the compiled checker (``checker``: a :class:`Checker`, or
    :class:`app.kinematics.core.Refused`). Never modified after construction, but for ``checker`` (and its bytes
    added to ``nbytes``)."""

    def __init__(self, robot: Robot, source: CollisionSource) -> None:
        model = robot.model
        self.geometry = pin.GeometryModel()
        self.links: list[str] = []
        self.triangles: list[int] = []  # per shape: a mesh's triangles, 0 for a primitive
        self.meshes = 0
        self.nbytes = 0
        for k, shape in enumerate(source.shapes):
            fid = robot.frame_ids.get(shape.link)  # the link's body frame
            if fid is None:
                raise InvalidRobot(f"collision shape {k} is fixed to {shape.link!r}, which is not a frame of the robot")
            frame = model.frames[fid]
            try:
                coal_shape = geometry(shape.kind, shape.size, shape.mesh, shape.scale)
            except (RuntimeError, ValueError) as exc:
                raise InvalidRobot(f"link {shape.link!r}: collision mesh {shape.uri!r} could not be read: {str(exc).splitlines()[0][:200]}") from None
            placement = frame.placement * pin.SE3(shape.X_LS[:3, :3].copy(), shape.X_LS[:3, 3].copy())
            self.geometry.addGeometryObject(pin.GeometryObject(f"{shape.link}/{k}", frame.parentJoint, fid, placement, coal_shape))
            self.links.append(shape.link)
            self.triangles.append(coal_shape.num_tris if shape.kind == "mesh" else 0)
            if shape.kind == "mesh":
                self.meshes += 1
                self.nbytes += MESH_TRIANGLE_BYTES * coal_shape.num_tris
        joints = [obj.parentJoint for obj in self.geometry.geometryObjects]
        parents = model.parents
        disabled = None if source.disabled is None else {frozenset(p) for p in source.disabled}
        candidates: list[tuple[int, int]] = []
        for i in range(len(joints)):
            for j in range(i + 1, len(joints)):
                a, b = joints[i], joints[j]
                if a == b or self.links[i] == self.links[j]:
                    continue  # one rigid body
                if disabled is not None:
                    if frozenset((self.links[i], self.links[j])) in disabled:
                        continue
                elif parents[a] == b or parents[b] == a:
                    continue
                candidates.append((i, j))
                if len(candidates) > source.max_pairs:
                    raise TooLarge(
                        f"robot {robot.name!r} has more than {source.max_pairs} collision pairs to check "
                        f"({len(joints)} shapes); the limit is KINSERVE_MAX_COLLISION_PAIRS"
                    )
        for i, j in candidates:
            self.geometry.addCollisionPair(pin.CollisionPair(i, j))
        self.pairs_from = "none" if not candidates else ("srdf" if disabled is not None else "adjacent+sampled")
        self._idle: list[pin.GeometryData] = []
        self._lock = threading.Lock()
        self.checker: Checker | core.Refused | None = None
        if disabled is None and candidates:
            self._drop_always_colliding(robot)
        self.pair_links = [(self.links[p.first], self.links[p.second]) for p in self.geometry.collisionPairs]
        self.pair_triangles = [self.triangles[p.first] + self.triangles[p.second] for p in self.geometry.collisionPairs]
        self.nbytes += PAIR_BYTES * len(self.pair_links) * (1 + GEOMETRY_DATA_POOL) + 2_000 * len(self.links)

    def _drop_always_colliding(self, robot: Robot) -> None:
        """Remove the pairs in collision in each of :data:`SAMPLES` random configurations within the limits
        (unbounded joints within (−π, π]); a pair found free once is not checked again."""
        rng = np.random.default_rng(SAMPLE_SEED)
        qs = robot.configurations(samples(robot, rng, SAMPLES))
        always = np.ones(len(self.geometry.collisionPairs), dtype=bool)
        gdata = pin.GeometryData(self.geometry)  # Pinocchio's own, warm-started from one sample to the next
        with robot.data() as data:
            for q in qs:
                pin.computeCollisions(robot.model, data, self.geometry, gdata, q, False)
                for k in np.flatnonzero(always).tolist():
                    if not gdata.collisionResults[k].isCollision():
                        always[k] = False
                        gdata.deactivateCollisionPair(int(k))
                if not always.any():
                    break
        kept = [p for k, p in enumerate(self.geometry.collisionPairs) if not always[k]]
        self.geometry.removeAllCollisionPairs()
        for pair in kept:
            self.geometry.addCollisionPair(pin.CollisionPair(pair.first, pair.second))

    @contextmanager
    def data(self) -> Iterator[pin.GeometryData]:
        """A ``pin.GeometryData`` with every pair active, no margin and cold checks (:func:`geometry_data`), returned
        to the pool afterwards."""
        with self._lock:
            gdata = self._idle.pop() if self._idle else None
        if gdata is None:
            gdata = geometry_data(self.geometry)
        try:
            yield gdata
        finally:
            with self._lock:
                if len(self._idle) < GEOMETRY_DATA_POOL:
                    self._idle.append(gdata)

    def summary(self) -> dict[str, int | str]:
        """The summary's ``collision`` field."""
        return {"geometries": len(self.links), "pairs": len(self.pair_links), "pairs_from": self.pairs_from}


_BUILD_LOCK = threading.Lock()


def collision_model(robot: Robot) -> CollisionModel | KinserveError:
    """``robot``'s collision model, built on first use, or the error that says why it has none (422: no shapes,
    a mesh it was not given; 413: too many pairs)."""
    built = robot.collision_cache
    if built is None:
        with _BUILD_LOCK:
            built = robot.collision_cache
            if built is None:
                built = _build(robot)
                robot.collision_cache = built
    return built


def _build(robot: Robot) -> CollisionModel | KinserveError:
    source = robot.collision_source
    if source is None or not source.shapes:
        why = source.unavailable if source is not None and source.unavailable else "its source has no collision shapes"
        return InvalidRobot(f"robot {robot.name!r} has no collision geometry: {why}")
    try:
        cm = CollisionModel(robot, source)
    except KinserveError as exc:
        return exc
    if cm.pair_links:
        checker_of(robot, cm)  # where batches use it: built with the model, so that the model cache counts it
    return cm


_CHECKER_LOCK = threading.Lock()


def checker_of(robot: Robot, cm: CollisionModel) -> Checker | None:
    """``cm``'s compiled self-collision checker (built and compared with the Python loop on first use), or None
    where self-collisions are checked by the Python loop: ``KINSERVE_CORE=numpy``, no compiled checker, a model it
    cannot take (said once in the log)."""
    if not core.collisions_compiled():
        return None
    built = cm.checker
    if built is None:
        with _CHECKER_LOCK:
            built = cm.checker
            if built is None:
                built = cm.checker = _build_checker(robot, cm)
    return built if isinstance(built, Checker) else None


def _build_checker(robot: Robot, cm: CollisionModel) -> Checker | core.Refused:
    check_us = 0.0
    try:
        buffer = pin.serialization.StreamBuffer()  # Boost's binary archive: every double bit for bit, ~0.5 kB a mesh triangle
        cm.geometry.saveToBinary(buffer)
        collider = core.collider(robot.model.saveToString(), buffer.view(), CHECKER_POOL)
        del buffer
        problem, check_us = _compare(robot, cm, collider)
    except Exception as exc:  # whatever the checker raises for this model, the Python loop checks it
        problem = f"{type(exc).__name__}: {str(exc)[:300]}"
    if problem:
        log.warning("robot %r: self-collisions checked by the Python loop, not the compiled checker: %s", robot.name, problem)
        return core.Refused(problem)
    meshes = MESH_TRIANGLE_BYTES * sum(cm.triangles) + 2_000 * len(cm.links)
    nbytes = meshes + model_copy_bytes(robot.model) + CHECKER_POOL * (PAIR_BYTES * len(cm.pair_links) + data_bytes(robot.model))
    cm.nbytes += nbytes
    return Checker(collider, check_us, nbytes)


def _compare(robot: Robot, cm: CollisionModel, collider: Any) -> tuple[str | None, float]:
    """Why ``collider`` does not check what the Python loop checks for ``robot`` (None when it does), on
    :data:`CHECKER_SAMPLES` configurations (zeros, then within the limits), every pair without a margin, every
    other pair with one and stopping at the first; and the µs one configuration's checks took it."""
    P = len(cm.pair_links)
    if (collider.nq, collider.ngeoms, collider.pairs) != (robot.model.nq, cm.geometry.ngeoms, [(p.first, p.second) for p in cm.geometry.collisionPairs]):
        return "its models' sizes or pairs differ from the Python models'", 0.0
    rng = np.random.default_rng(0)
    qs = robot.configurations(np.vstack([np.zeros(robot.dof), samples(robot, rng, CHECKER_SAMPLES - 1)]))
    every, alternate = np.ones(P, dtype=bool), np.arange(P) % 2 == 0
    hit_m, flags_m = np.empty(len(qs), dtype=bool), np.empty((len(qs), P), dtype=bool)
    collider.check(qs, alternate, 0.02, True, hit_m, flags_m, 1)  # (and the first call makes its Data, kept for the next)
    hit, flags = np.empty(len(qs), dtype=bool), np.empty((len(qs), P), dtype=bool)
    t0 = time.perf_counter()
    collider.check(qs, every, 0.0, False, hit, flags, 1)
    check_us = 1e6 * (time.perf_counter() - t0) / len(qs)
    gdata = geometry_data(cm.geometry)  # its own: the pool's keep no margin
    with robot.data() as data:
        for b, q in enumerate(qs):
            expected = pin.computeCollisions(robot.model, data, cm.geometry, gdata, q, False)
            if hit[b] != expected or flags[b].tolist() != [gdata.collisionResults[k].isCollision() for k in range(P)]:
                return "its flags differ from Pinocchio's computeCollisions in Python", check_us
            for k in range(P):
                gdata.collisionRequests[k].security_margin = 0.02
                if not alternate[k]:
                    gdata.deactivateCollisionPair(k)
            expected = pin.computeCollisions(robot.model, data, cm.geometry, gdata, q, True)
            # where it stopped: the first active pair in collision (the later pairs' results are the last call's)
            first = [k for k in range(P) if alternate[k] and gdata.collisionResults[k].isCollision()][:1]
            if hit_m[b] != expected or np.flatnonzero(flags_m[b]).tolist() != first:
                return "its flags with a margin, some pairs and stopping at the first differ from Pinocchio's in Python", check_us
            for k in range(P):
                gdata.collisionRequests[k].security_margin = 0.0
                gdata.activateCollisionPair(k)
    return None, check_us


def summary(robot: Robot) -> dict[str, int | str]:
    """The robot summary's ``collision`` field: shapes, pairs checked and where the pairs came from."""
    built = collision_model(robot)
    if isinstance(built, KinserveError):
        return {"geometries": 0, "pairs": 0, "pairs_from": "none"}
    return built.summary()


def check(robot: Robot, cm: CollisionModel, qs: np.ndarray, scene: Scene, first: bool = False) -> list[Outcome]:
    """Self-collision (``scene.self_check``) and robot–obstacle checks at each Pinocchio configuration of ``qs``
    (B, nq): the pairs within ``scene.margin`` and, with ``scene.distance``, the closest pair. With ``first`` (and
    no distance) a configuration's checks stop at its first pair in collision: ``in_collision`` is exact, ``pairs``
    holds that pair (collision-aware IK asks only whether)."""
    model, geom = robot.model, cm.geometry
    active = [k for k, (a, b) in enumerate(cm.pair_links) if frozenset((a, b)) not in scene.ignore] if scene.self_check else []
    request = coal.CollisionRequest()
    request.security_margin = scene.margin
    distance_request = coal.DistanceRequest()
    distance_request.gjk_tolerance = GJK_TOLERANCE
    checks = [
        (obstacle, [g for g, obj in enumerate(geom.geometryObjects) if obj.parentJoint != obstacle.holder_joint
                    and frozenset((cm.links[g], obstacle.name)) not in scene.ignore])
        for obstacle in scene.obstacles
    ]
    shapes_of = [obj.geometry for obj in geom.geometryObjects]
    on_base = [obj.parentJoint == 0 for obj in geom.geometryObjects]
    out: list[Outcome] = []
    first = first and not scene.distance
    # the compiled checker: the active pairs only (the others are not checked), stopping at the first in collision
    # with ``first`` (the one found in order), the same computeCollisions per configuration as below
    checker = checker_of(robot, cm) if active else None
    compiled: tuple[np.ndarray, np.ndarray] | None = None
    if checker is not None:
        mask = np.zeros(len(cm.pair_links), dtype=bool)
        mask[active] = True
        compiled = checker.run(qs, mask, scene.margin, first)
        if not checks and not scene.distance:  # self-collisions alone: the answer is the flags
            hit, flags = compiled
            return [_flagged(cm, flags[b]) if h else Outcome() for b, h in enumerate(hit.tolist())]
    # Pinocchio stops at the first pair in collision, ignored or not, leaving the later pairs' results as they were:
    # stopping early is right only when no pair is ignored (then the first one found in order is the one it stopped at)
    stop = first and len(active) == len(cm.pair_links)
    padded = scene.margin != 0.0 and compiled is None  # the pool's data keep a margin of 0 (50 µs a call to set 17 pairs' and back)
    with robot.data() as data, cm.data() as gdata:
        for k in range(len(cm.pair_links) if padded else 0):
            gdata.collisionRequests[k].security_margin = scene.margin
        try:
            for b, q in enumerate(qs):
                outcome = Outcome()
                hits: dict[tuple[str, str], None] = {}
                if compiled is not None:  # its flags, then the shapes placed at q for the obstacles and distances
                    if compiled[0][b]:
                        hits = dict.fromkeys(_flagged(cm, compiled[1][b]).pairs)
                    pin.updateGeometryPlacements(model, data, geom, gdata, q)
                elif active:  # joints and shapes placed at q, every pair checked: True when any pair is in collision
                    if pin.computeCollisions(model, data, geom, gdata, q, stop):
                        for k in active:
                            if gdata.collisionResults[k].isCollision():
                                hits[cm.pair_links[k]] = None
                                if first:
                                    break
                else:
                    pin.updateGeometryPlacements(model, data, geom, gdata, q)
                placed = [transform(X) for X in gdata.oMg] if scene.distance or checks else []
                if active and scene.distance:  # coal's free function: Pinocchio's distance functors keep state between calls
                    for k in active:
                        pair = geom.collisionPairs[k]
                        res = coal.DistanceResult()
                        coal.distance(shapes_of[pair.first], placed[pair.first], shapes_of[pair.second], placed[pair.second], distance_request, res)
                        outcome.closest = _closer(outcome.closest, cm.pair_links[k], res)
                for index, (obstacle, shapes) in enumerate(checks):
                    if first and hits:
                        break
                    X_WO = obstacle.X if obstacle.frame_id is None else pin.updateFramePlacement(model, data, obstacle.frame_id).homogeneous @ obstacle.X
                    tf_o = transform(X_WO)
                    for g in shapes:
                        still = obstacle.frame_id is None and on_base[g]  # the same answer at every q
                        known = scene.fixed.get((index, g)) if still else None
                        if known is None:
                            collides = coal.collide(shapes_of[g], placed[g], obstacle.geometry, tf_o, request, coal.CollisionResult())
                            res = None
                            if scene.distance:
                                res = coal.DistanceResult()
                                coal.distance(shapes_of[g], placed[g], obstacle.geometry, tf_o, distance_request, res)
                            known = (bool(collides), res)
                            if still:
                                scene.fixed[(index, g)] = known
                        if known[0]:
                            hits[(cm.links[g], obstacle.name)] = None
                            if first:
                                break
                        if known[1] is not None:
                            outcome.closest = _closer(outcome.closest, (cm.links[g], obstacle.name), known[1], index)
                outcome.pairs = list(hits)
                outcome.in_collision = bool(hits)
                out.append(outcome)
        finally:
            for k in range(len(cm.pair_links) if padded else 0):
                gdata.collisionRequests[k].security_margin = 0.0
    return out


def _flagged(cm: CollisionModel, flags: np.ndarray) -> Outcome:
    """A configuration in self-collision: its link pairs of the pairs marked in ``flags`` (P,), in pair order, each once."""
    pairs = list(dict.fromkeys(cm.pair_links[k] for k in np.flatnonzero(flags).tolist()))
    return Outcome(in_collision=True, pairs=pairs)


SEGMENT_CHUNK = 32  # configurations of a segment checked at once (the rest only if none of them collides)


@dataclass(frozen=True)
class SegmentOutcome:
    """A segment q_a → q_b: whether none of its checked configurations collides, how many were checked (of
    ``steps`` + 1), and the first in collision: its t ∈ [0, 1], joint values and pairs."""

    valid: bool
    checked: int
    steps: int
    at: float | None = None
    q: np.ndarray | None = None
    pairs: list[tuple[str, str]] = field(default_factory=list)


def segment_steps(Q_a: np.ndarray, Q_b: np.ndarray, resolution: float) -> np.ndarray:
    """Steps per segment (B,): ⌈max_k |q_b,k − q_a,k| / resolution⌉, at least 1."""
    return np.maximum(1, np.ceil(np.abs(Q_b - Q_a).max(axis=1, initial=0.0) / resolution)).astype(int)


def check_segment(robot: Robot, cm: CollisionModel, q_a: np.ndarray, q_b: np.ndarray, resolution: float, scene: Scene) -> SegmentOutcome:
    """The joint values q_a + (i/n)·(q_b − q_a), i = 0…n (n from :func:`segment_steps`), checked in order
    (:func:`check`, ``scene`` without distances) until one is in collision."""
    n = int(segment_steps(q_a[None], q_b[None], resolution)[0])
    for start in range(0, n + 1, SEGMENT_CHUNK):
        t = np.arange(start, min(start + SEGMENT_CHUNK, n + 1)) / n
        Q = q_a + t[:, None] * (q_b - q_a)
        for k, outcome in enumerate(check(robot, cm, robot.configurations(Q), scene)):
            if outcome.in_collision:
                return SegmentOutcome(False, start + k + 1, n, float(t[k]), Q[k], outcome.pairs)
    return SegmentOutcome(True, n + 1, n)


def _closer(best: Contact | None, names: tuple[str, str], result: coal.DistanceResult, obstacle: int | None = None) -> Contact | None:
    """``best``, or the pair of ``result`` when it is closer."""
    d = float(result.min_distance)
    if best is not None and best.distance <= d:
        return best
    p1, p2 = np.array(result.getNearestPoint1()), np.array(result.getNearestPoint2())
    given = np.array(result.normal)
    length = float(np.linalg.norm(given))
    normal: np.ndarray | None = given / length if length >= 0.5 else None
    if normal is None:  # coal gives no normal for a pair of meshes: the direction between the witness points
        gap = p2 - p1
        norm = float(np.linalg.norm(gap))
        normal = gap / norm if norm > 1e-12 else None
    return Contact(names[0], names[1], d, np.stack([p1, p2]), normal, obstacle)


def distance_gradient(robot: Robot, q: np.ndarray, contact: Contact, scene: Scene) -> np.ndarray | None:
    """∂d/∂q (dof,) of the contact's distance at the Pinocchio configuration ``q``: ḋ = nᵀ(v_b − v_a), with v_a and
    v_b the world velocities of the witness points as points of their bodies (an obstacle fixed in the world does
    not move; an attached one moves with its frame), so ∂d/∂q = nᵀ(J_b(p_b) − J_a(p_a)) with J the point Jacobians
    in world axes. None where the pair has no normal (meshes in contact)."""
    if contact.normal is None:
        return None
    frames: list[int | None] = [robot.frame_ids[contact.a], None]
    if contact.obstacle is None:
        frames[1] = robot.frame_ids[contact.b]
    else:
        frames[1] = scene.obstacles[contact.obstacle].frame_id
    rates = np.zeros((2, robot.dof))
    with robot.data() as data:
        for k, (frame_id, p) in enumerate(zip(frames, contact.points, strict=True)):
            if frame_id is None:
                continue
            J = as_6xn(pin.computeFrameJacobian(robot.model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED), robot.model.nv)
            rates[k] = contact.normal @ (J[:3] - pin.skew(p - data.oMf[frame_id].translation) @ J[3:])  # v_p = v_F + ω × (p − o_F)
    return rates[1] - rates[0]
