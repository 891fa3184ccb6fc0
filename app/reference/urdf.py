"""A URDF kinematic tree as a :class:`Chain`, from joint rows a URDF reader gives.

Each row: ``name``, ``type`` (revolute | continuous | prismatic | fixed),
``parent`` and ``child`` link names, ``origin`` (4×4, child frame in parent
link frame at zero joint value), ``axis`` (in the child frame) and optional
``mimic`` = (joint name, multiplier, offset), and optional ``inertial`` = (mass,
origin 4×4 of the centre-of-mass frame in the child link frame, 3×3 inertia
about the centre of mass in that frame's axes) of the child link, as URDF
``<inertial>`` says. The joint frame is the child
link frame (URDF spec); a link's named frame is its joint frame, the root
link's is the world. Continuous joints are revolute joints without limits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .chain import Chain, ChainJoint, LinkInertia


def _body(inertial: Any) -> LinkInertia | None:
    """A URDF ``<inertial>`` (mass, origin, inertia) as a body in the link (= joint) frame."""
    if inertial is None:
        return None
    mass, origin, inertia = inertial
    R, p = np.asarray(origin, dtype=float)[:3, :3], np.asarray(origin, dtype=float)[:3, 3]
    return LinkInertia(float(mass), p, R @ np.asarray(inertia, dtype=float) @ R.T)


def chain_from_urdf_joints(
    rows: Sequence[Mapping[str, Any]], dof_names: Sequence[str], locked: Mapping[str, float] | None = None
) -> Chain:
    """The tree of ``rows``; ``dof_names`` orders the independent coordinates q; ``locked`` joints are held at
    their values (rad or m: mimic joints of a locked joint named with theirs)."""
    by_child = {row["child"]: row for row in rows}
    children: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        children.setdefault(row["parent"], []).append(row)
    roots = {row["parent"] for row in rows} - set(by_child)
    if len(roots) != 1:
        raise ValueError(f"expected one root link, found {sorted(roots)}")
    root = roots.pop()
    dof_index = {name: i for i, name in enumerate(dof_names)}
    joints: list[ChainJoint] = []
    link_joint: dict[str, int] = {root: -1}
    frames: dict[str, tuple[int, np.ndarray]] = {root: (-1, np.eye(4))}
    queue = [root]
    while queue:  # breadth first: parents before children
        link = queue.pop(0)
        for row in children.get(link, []):
            kind = "revolute" if row["type"] == "continuous" else row["type"]
            multiplier, offset, dof = 1.0, 0.0, dof_index.get(row["name"])
            if locked and row["name"] in locked:
                offset = float(locked[row["name"]])
            elif row.get("mimic") is not None:
                target, multiplier, offset = row["mimic"]
                dof = dof_index[target]
            axis = np.asarray(row.get("axis") if row.get("axis") is not None else [1.0, 0.0, 0.0], dtype=float)
            if kind == "fixed" or not np.linalg.norm(axis) > 0:
                axis = np.array([1.0, 0.0, 0.0])  # unused by a fixed joint
            joints.append(
                ChainJoint(
                    name=row["name"],
                    parent=link_joint[link],
                    origin=np.asarray(row["origin"], dtype=float),
                    kind=kind,
                    axis=axis / np.linalg.norm(axis),
                    dof=None if kind == "fixed" else dof,
                    multiplier=float(multiplier),
                    offset=float(offset),
                    body=_body(row.get("inertial")),
                )
            )
            index = len(joints) - 1
            link_joint[row["child"]] = index
            frames[row["child"]] = (index, np.eye(4))
            frames.setdefault(row["name"], (index, np.eye(4)))
            queue.append(row["child"])
    return Chain(joints=tuple(joints), frames=frames, ndof=len(dof_names))
