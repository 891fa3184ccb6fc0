"""Where a robot's collision shapes come from: a URDF's ``<collision>`` elements, or capsules along a DH table's links.

A URDF ``<collision>`` is a box (full lengths), a sphere, a cylinder (radius, length along z) or a mesh, at its
``<origin>`` in the link frame (URDF has no capsule). A mesh is used only when ``meshes`` resolves its URI to a
file the service holds (a built-in's example-robot-data file, an uploaded package's file): the service never
reads a path a URDF names. A robot whose collision elements the service cannot use keeps loading, with a
collision model that is ``unavailable`` and says why (``/collisions`` answers 422 with that reason).

A DH link i is a capsule of radius ``radius`` (default :data:`DH_RADIUS`; 0 leaves the link out) along the
segments that move with joint i, in joint i's frame: from (0, 0, −dᵢ) to its origin (a revolute row's dᵢ lies on
its own axis, so the segment is rigid with the link; a prismatic row's varies, and is left out) and from the
origin to (aᵢ, 0, 0), the next frame's origin (aᵢ of the row, or of the next row in the modified convention).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from ..kinematics.collision import CollisionSource, Shape
from .sources import DHTable

DH_RADIUS = 0.05  # m: a DH link's capsule radius when its row gives none
MeshResolver = Callable[[str], Path | None]  # a mesh URI as the URDF writes it → the file, or None when not held


MAX_SHAPES = 4096  # <collision> elements a URDF's collision model reads at most


def _floats(text: str | None, count: int, what: str, default: tuple[float, ...] | None = None) -> tuple[float, ...]:
    """``count`` finite numbers from an attribute; ValueError naming ``what`` otherwise."""
    if text is None:
        if default is None:
            raise ValueError(f"{what} is missing")
        return default
    words = text.split()
    try:
        values = tuple(float(w) for w in words)
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what} must be {count} finite number{'s' if count > 1 else ''}; got {text[:80]!r}")
    return values


def _origin(element: etree._Element | None, where: str) -> np.ndarray:
    """The 4×4 placement of an ``<origin xyz rpy>`` (identity when absent): R = Rz(y)·Ry(p)·Rx(r)."""
    X = np.eye(4)
    if element is None:
        return X
    X[:3, 3] = _floats(element.get("xyz"), 3, f"{where} origin xyz", (0.0, 0.0, 0.0))
    r, p, y = _floats(element.get("rpy"), 3, f"{where} origin rpy", (0.0, 0.0, 0.0))
    X[:3, :3] = pin.rpy.rpyToMatrix(r, p, y)
    return X


def _shape(link: str, element: etree._Element, meshes: MeshResolver | None) -> Shape | None:
    """One ``<collision>`` element as a shape (None for an empty ``<geometry>``); ValueError saying what is wrong."""
    where = f"link {link!r}: <collision>"
    X_LS = _origin(element.find("origin"), where)
    geometry = element.find("geometry")
    kinds = [] if geometry is None else [g for g in geometry if isinstance(g.tag, str)]
    if not kinds:
        return None
    g = kinds[0]
    if g.tag == "box":
        size = _floats(g.get("size"), 3, f"{where} box size")
    elif g.tag == "sphere":
        size = _floats(g.get("radius"), 1, f"{where} sphere radius")
    elif g.tag == "cylinder":
        size = _floats(g.get("radius"), 1, f"{where} cylinder radius") + _floats(g.get("length"), 1, f"{where} cylinder length")
    elif g.tag == "mesh":
        uri = g.get("filename") or ""
        scale = _floats(g.get("scale"), 3, f"{where} mesh scale", (1.0, 1.0, 1.0))
        if not all(scale):
            raise ValueError(f"{where} mesh scale must be non-zero; got {list(scale)}")
        file = meshes(uri) if meshes is not None else None
        if file is None:
            raise ValueError(
                f"{where} names the mesh {uri[:200]!r}, which the service does not hold (it reads the curated built-in "
                "arms' meshes and those of a package uploaded with POST /robots/package, never a path a URDF names)"
            )
        return Shape(link, "mesh", (), X_LS, file, uri, (scale[0], scale[1], scale[2]))
    else:
        raise ValueError(f"{where} has a <{str(g.tag)[:40]}> geometry; URDF's are box, sphere, cylinder and mesh")
    if not all(v > 0 for v in size):
        raise ValueError(f"{where} {g.tag} sizes must be positive; got {list(size)}")
    return Shape(link, str(g.tag), size, X_LS)


def urdf_source(
    collisions: Sequence[tuple[str, etree._Element]],
    meshes: MeshResolver | None,
    disabled: Sequence[tuple[str, str]] | None,
    max_pairs: int,
) -> CollisionSource:
    """The collision shapes of a URDF's ``<collision>`` elements (with their links' names), the SRDF's disabled
    link pairs (None: no SRDF) and the most pairs its model may check (``KINSERVE_MAX_COLLISION_PAIRS``). Any
    element the service cannot read leaves the robot without a collision model, saying why."""
    if len(collisions) > MAX_SHAPES:
        return CollisionSource(max_pairs=max_pairs, unavailable=f"its URDF has {len(collisions)} <collision> elements; at most {MAX_SHAPES} are read")
    shapes: list[Shape] = []
    for link, element in collisions:
        try:
            shape = _shape(link, element, meshes)
        except ValueError as exc:
            return CollisionSource(max_pairs=max_pairs, unavailable=str(exc))
        if shape is not None:
            shapes.append(shape)
    return CollisionSource(tuple(shapes), None if disabled is None else tuple(disabled), max_pairs)


def _segment(link: str, start: np.ndarray, end: np.ndarray, radius: float) -> Shape:
    """A capsule of ``radius`` from ``start`` to ``end`` (link frame, m): its z axis along the segment."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    X_LS = np.eye(4)
    X_LS[:3, 3] = (start + end) / 2
    if length > 1e-12:
        z = axis / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        X_LS[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    return Shape(link, "capsule", (radius, length), X_LS)


def dh_source(table: DHTable, max_pairs: int) -> CollisionSource:
    """Capsules along the links of a DH table (see the module docstring): shapes of frame ``linkI`` placed in
    joint i's frame, which is link frame {i} for the modified convention and {i}·(Tx(aᵢ)·Rx(αᵢ))⁻¹ for the
    standard one."""
    shapes: list[Shape] = []
    links = table.links
    for i, row in enumerate(links, start=1):
        radius = DH_RADIUS if row.radius is None else row.radius
        if radius == 0:
            continue
        a = row.a if table.convention == "standard" else (links[i].a if i < len(links) else 0.0)
        d = row.d if row.type == "revolute" else 0.0
        # in joint i's frame; frame link{i} sits at Tx(aᵢ)·Rx(αᵢ) of it (standard) or on it (modified)
        X_JL = np.eye(4)
        if table.convention == "standard":
            c, s = math.cos(row.alpha), math.sin(row.alpha)
            X_JL[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
            X_JL[0, 3] = row.a
        X_LJ = np.linalg.inv(X_JL)
        ends = [np.array([0.0, 0.0, -d]), np.zeros(3), np.array([a, 0.0, 0.0])]
        pieces = [(ends[0], ends[1])] if d else []
        if a or not pieces:
            pieces.append((ends[1], ends[2]))
        for start, end in pieces:
            capsule = _segment(f"link{i}", start, end, radius)
            shapes.append(Shape(capsule.link, "capsule", capsule.size, X_LJ @ capsule.X_LS))
    return CollisionSource(tuple(shapes), None, max_pairs)
