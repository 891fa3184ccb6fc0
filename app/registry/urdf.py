"""URDF text → validated ``pin.Model``.

Order of checks, cheapest and safest first: size; no document type declaration
or entity (the vectors of XML bombs and external-entity reads) before any
parsing; a hardened lxml parse (no DTD, no entities, no network); yourdfpy's
own model and validation (meshes never opened); structural checks that
yourdfpy leaves to the user (one root, no cycles, known parents and children,
unique names, finite numbers, mimic targets); then Pinocchio, with mimic
joints kept as mimic joints.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import yourdfpy
from lxml import etree

from ..errors import InvalidRobot, TooLarge
from ..kinematics.robot import Robot

JOINT_TYPES = {"revolute", "continuous", "prismatic", "fixed"}
_DECLARATION = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


@dataclass(frozen=True)
class UrdfLimits:
    """Limits applied before any parsing work (bytes, links, joints)."""

    max_bytes: int = 2_000_000
    max_links: int = 1000
    max_joints: int = 1000


def _parse_xml(text: bytes) -> etree._Element:
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False, huge_tree=False, remove_comments=True
    )
    try:
        root = etree.fromstring(text, parser=parser)
    except etree.XMLSyntaxError as exc:
        raise InvalidRobot(f"urdf is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise InvalidRobot(f"urdf: the root element must be <robot>; got <{root.tag}>")
    if not root.get("name"):
        raise InvalidRobot("urdf: <robot> needs a name attribute")
    return root


def _finite(values: np.ndarray | list[float] | None, what: str) -> None:
    if values is None:
        return
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidRobot(f"urdf: {what} must be finite numbers; got {arr.tolist()}")


def _check_structure(robot: yourdfpy.Robot) -> None:
    """What a kinematic tree needs and yourdfpy does not check."""
    link_names = [link.name for link in robot.links]
    joint_names = [joint.name for joint in robot.joints]
    for kind, names in (("link", link_names), ("joint", joint_names)):
        seen: set[str] = set()
        for n in names:
            if n in seen:
                raise InvalidRobot(f"urdf: duplicate {kind} name {n!r}")
            seen.add(n)
    links = set(link_names)
    parent_of: dict[str, str] = {}
    for joint in robot.joints:
        where = f"joint {joint.name!r}"
        if joint.type not in JOINT_TYPES:
            if joint.type == "floating" or joint.type == "planar":
                raise InvalidRobot(f"urdf: {where} is {joint.type!r}; only fixed-base robots with 1-DoF joints are supported")
            raise InvalidRobot(f"urdf: {where} has unknown type {joint.type!r}; expected one of {sorted(JOINT_TYPES)}")
        for end in (joint.parent, joint.child):
            if end not in links:
                raise InvalidRobot(f"urdf: {where} refers to link {end!r}, which the file does not define")
        if joint.child in parent_of:
            raise InvalidRobot(f"urdf: link {joint.child!r} is the child of two joints; a URDF is a tree")
        parent_of[joint.child] = joint.parent
        _finite(joint.origin, f"{where} origin")
        if joint.type != "fixed":
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            _finite(axis, f"{where} axis")
            if np.linalg.norm(axis) < 1e-9:
                raise InvalidRobot(f"urdf: {where} has a zero axis")
        if joint.limit is not None:
            for attr in ("lower", "upper", "effort", "velocity"):
                value = getattr(joint.limit, attr, None)
                if value is not None and not math.isfinite(value):
                    raise InvalidRobot(f"urdf: {where} limit {attr} must be finite; got {value}")
            lo, hi = joint.limit.lower, joint.limit.upper
            if joint.type in ("revolute", "prismatic") and lo is not None and hi is not None and lo > hi:
                raise InvalidRobot(f"urdf: {where} has lower limit {lo} above upper limit {hi}")
        if joint.mimic is not None:
            if joint.mimic.joint not in joint_names:
                raise InvalidRobot(f"urdf: {where} mimics unknown joint {joint.mimic.joint!r}")
            _finite([joint.mimic.multiplier or 0.0, joint.mimic.offset or 0.0], f"{where} mimic")
    roots = [n for n in link_names if n not in parent_of]
    if len(roots) != 1:
        if not roots:
            raise InvalidRobot("urdf: every link has a parent, so the joints form a cycle; a URDF is a tree")
        raise InvalidRobot(f"urdf: {len(roots)} links have no parent ({', '.join(roots[:10])}); a URDF has exactly one root")
    for link in link_names:  # the single root must reach every link: no cycles among the rest
        seen_path: set[str] = set()
        node = link
        while node in parent_of:
            if node in seen_path:
                raise InvalidRobot(f"urdf: the joints form a cycle through link {node!r}; a URDF is a tree")
            seen_path.add(node)
            node = parent_of[node]
    for link in robot.links:
        if link.inertial is not None:
            _finite(link.inertial.origin, f"link {link.name!r} inertial origin")
            _finite([link.inertial.mass or 0.0], f"link {link.name!r} mass")
            _finite(link.inertial.inertia, f"link {link.name!r} inertia")


def pinocchio_reason(exc: Exception) -> str:
    """The 'message' and 'hint' of a Pinocchio exception, without C++ file paths and signatures."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    keep = [line for line in lines if line.startswith(("message:", "hint:"))]
    picked = [lines[i + 1] for i, line in enumerate(lines[:-1]) if line in ("message:", "hint:")]
    text = "; ".join(picked or [k.split(":", 1)[1].strip() for k in keep if ":" in k] or lines[-1:] or [type(exc).__name__])
    return text[:300]


def build_urdf_robot(
    text: str | bytes,
    *,
    name: str | None = None,
    tip_frame: str | None = None,
    limits: UrdfLimits = UrdfLimits(),
) -> Robot:
    """Validate a URDF document and build its :class:`Robot`; raises :class:`InvalidRobot` with the reason."""
    raw = text.encode("utf-8") if isinstance(text, str) else text
    if len(raw) > limits.max_bytes:
        raise TooLarge(f"urdf is {len(raw)} bytes; the limit (KINSERVE_MAX_URDF_BYTES) is {limits.max_bytes}")
    if _DECLARATION.search(raw):
        raise InvalidRobot(
            "urdf carries a document type declaration (<!DOCTYPE or <!ENTITY); URDF never needs one "
            "and it is refused because entities are how XML bombs and external-entity reads work"
        )
    root = _parse_xml(raw)
    n_links, n_joints = len(root.findall("link")), len(root.findall("joint"))
    if n_links > limits.max_links:
        raise TooLarge(f"urdf has {n_links} links; the limit (KINSERVE_MAX_LINKS) is {limits.max_links}")
    if n_joints > limits.max_joints:
        raise TooLarge(f"urdf has {n_joints} joints; the limit (KINSERVE_MAX_JOINTS) is {limits.max_joints}")
    try:
        parsed = yourdfpy.URDF(
            robot=yourdfpy.URDF._parse_robot(root), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except (ValueError, TypeError, KeyError, AttributeError, IndexError) as exc:
        raise InvalidRobot(f"urdf could not be read by yourdfpy: {type(exc).__name__}: {exc}") from None
    if not parsed.validate(validation_fn=lambda errors: not errors):
        reasons = "; ".join(str(e) for e in parsed._errors[:5])
        raise InvalidRobot(f"urdf failed yourdfpy validation: {reasons}")
    _check_structure(parsed.robot)
    if not any(j.type != "fixed" for j in parsed.robot.joints):
        raise InvalidRobot("urdf has no movable joint (revolute, continuous or prismatic): there is nothing to move")
    try:
        model = pin.buildModelFromXML(etree.tostring(root, encoding="unicode"), mimic=True)
    except (RuntimeError, ValueError) as exc:
        raise InvalidRobot(f"urdf was rejected by Pinocchio's URDF parser: {pinocchio_reason(exc)}") from None
    return Robot(model, name=name or parsed.robot.name, source="urdf", tip_frame=tip_frame)
