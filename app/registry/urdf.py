"""URDF text → validated ``pin.Model``.

Order of checks, cheapest and safest first: size; the XML read safely (:mod:`app.registry.xmlread`: decoding
(BOM, XML 1.0 Appendix F, the declared encoding), so the checks below see the text the parser
will see; no document type declaration or entity (the vectors of XML bombs and
external-entity reads) outside comments, CDATA and processing instructions; a
hardened lxml parse (no DTD, no entities, no network, depth ≤ 256) that is
checked again for a DTD or entity node; xacro refused); counts (links, joints, degrees of
freedom: ``pin.Data`` grows like n³), name lengths, joint axes and every number
Pinocchio reads (urdfdom's plain decimal form only, then rewritten as Python reads
it, so that yourdfpy and Pinocchio read the same document; an <inertial> needs
<mass value>, an <inertia> all six moments: urdfdom otherwise drops the link's
mass) on the parsed tree, before any model is built; yourdfpy's own model and
validation (meshes never opened); structural checks that yourdfpy leaves to the user (one root, no
cycles, known parents and children, unique names, finite numbers, mimic
targets); then Pinocchio, with mimic joints kept as mimic joints (a continuous joint in a mimic pair built by angle),
whose ``<limit>`` (which Pinocchio drops) the :class:`Robot` carries for IK, refused when no value of the joint
they follow satisfies them.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import yourdfpy
from lxml import etree

from ..errors import InvalidRobot, TooLarge, close_matches
from ..kinematics.ik import Limits
from ..kinematics.robot import MimicJoint, MimicLimits, Robot, finite_limit
from . import locking
from .collision_shapes import MeshResolver, urdf_source
from .sources import SYMMETRY_TOL, nearest_inertia
from .srdf import Srdf, read_srdf
from .xmlread import read_xml

JOINT_TYPES = {"revolute", "continuous", "prismatic", "fixed"}
_XINCLUDE = ("{http://www.w3.org/2001/XInclude}", "{http://www.w3.org/2003/XInclude}")
_KEEP = {  # the elements of a URDF that kinematics and dynamics read, by parent
    "link": {"inertial"},
    "joint": {"parent", "child", "origin", "axis", "limit", "mimic", "dynamics", "calibration", "safety_controller"},
}
# A number as urdfdom's C++ stream reads it, and nothing Python's float reads beyond (1_0, ١, " 1 ", "inf").
# (NaN and infinity pass here to be refused as not finite.) No two runs of digits may meet without a "." between
# them: [0-9]+\.?[0-9]* split a long run of digits every way before failing (O(n²) under the GIL, G3).
_NUMBER = re.compile(r"[+-]?(?:(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|nan|inf|infinity)", re.IGNORECASE)
_ASCII_SPACE = str.maketrans("\t\n\r", "   ")
_JOINT_NUMBERS = {  # the numbers urdfdom reads from a joint's elements, besides origin and axis
    "limit": ("lower", "upper", "effort", "velocity"),
    "mimic": ("multiplier", "offset"),
    "dynamics": ("damping", "friction"),
    "safety_controller": ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"),
    "calibration": ("rising", "falling"),
}
BUILD_NAME = "kinserve-build-order-"  # joints renamed so while Pinocchio builds them (see _named_in_order)
_MAX_DOUBLE = repr(sys.float_info.max)  # the largest number urdfdom reads ("inf" it does not)


@dataclass(frozen=True)
class UrdfLimits:
    """Limits applied before any model is built (bytes, links, joints, degrees of freedom, name length)."""

    max_bytes: int = 2_000_000
    max_links: int = 1000
    max_joints: int = 1000
    max_dof: int = 64
    max_name_chars: int = 256
    max_collision_pairs: int = 10_000


def _words(text: str) -> list[str]:
    """``text`` split at ASCII whitespace (Python's ``str.split`` also splits at U+00A0 and the like)."""
    return text.translate(_ASCII_SPACE).split(" ") if text else []


def _numbers(text: str, count: int) -> list[float] | None:
    """``count`` numbers in the plain decimal form urdfdom's C++ stream reads (ASCII digits, no ``_``),
    separated by ASCII whitespace; None when ``text`` is anything else (Python's ``float`` reads more)."""
    words = [w for w in _words(text) if w]
    if len(words) != count or not all(_NUMBER.fullmatch(w) for w in words):
        return None
    return [float(w) for w in words]


def _vector(element: etree._Element | None, attr: str, where: str) -> np.ndarray | None:
    """``element``'s attribute as 3 finite numbers (None when absent), rewritten as Python reads them so that
    yourdfpy and Pinocchio see the same; 422 naming ``where`` otherwise."""
    text = element.get(attr) if element is not None else None
    if element is None or text is None:
        return None
    values = _numbers(text, 3)
    if values is None:
        raise InvalidRobot(f"urdf: {where} {attr} must be 3 numbers; got {text[:80]!r}")
    v = np.array(values)
    if not np.all(np.isfinite(v)):
        raise InvalidRobot(f"urdf: {where} {attr} must be finite numbers; got {text[:80]!r}")
    element.set(attr, " ".join(repr(c) for c in values))
    return v


def _scalars(element: etree._Element, where: str, attrs: tuple[str, ...], required: bool = False) -> None:
    """Each of ``element``'s ``attrs`` one finite number, rewritten as Python reads it (urdfdom refuses a
    trailing space, ``1_0`` or non-ASCII digits that Python's ``float`` reads, and then drops a link's
    <inertial> silently); with ``required``, every one of them present (as urdfdom requires)."""
    tag = element.tag
    for attr in attrs:
        text = element.get(attr)
        if text is None:
            if required:
                raise InvalidRobot(f"urdf: {where} <{tag}> needs {', '.join(attrs)}; {attr} is missing")
            continue
        values = _numbers(text, 1)
        if values is None:
            raise InvalidRobot(f"urdf: {where} <{tag}> {attr} must be a number (e.g. 0.25 or 1e-3); got {text[:80]!r}")
        if not math.isfinite(values[0]):
            raise InvalidRobot(f"urdf: {where} <{tag}> {attr} must be finite; got {text[:80]!r}")
        element.set(attr, repr(values[0]))


def _inertial(link: etree._Element) -> None:
    """A link's <inertial> as urdfdom reads it, or a 422 naming the link: a <mass value> and an <inertia>
    with all six moments (urdfdom drops an <inertial> without them, and Pinocchio builds the link massless)."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    where = f"link {link.get('name')!r} inertial"
    for attr in ("xyz", "rpy"):
        _vector(inertial.find("origin"), attr, f"{where} origin")
    mass = inertial.find("mass")
    if mass is None:
        raise InvalidRobot(f"urdf: {where} has no <mass value=...>; an <inertial> needs one (kg)")
    _scalars(mass, where, ("value",), required=True)
    inertia = inertial.find("inertia")
    if inertia is not None:
        _scalars(inertia, where, ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), required=True)


def _unit_axis(joint: etree._Element, where: str) -> None:
    """Replace the joint's ``<axis xyz>`` by the unit vector along it (scaled by its largest component
    first, so 1e200 does not overflow); refuse a malformed, non-finite, zero or denormal axis."""
    axis = joint.find("axis")
    if axis is None:
        return  # URDF's default axis, (1, 0, 0)
    text = axis.get("xyz")
    if text is None:  # urdfdom applies the default only without the element: it would build a zero axis
        raise InvalidRobot(
            f"urdf: {where} has an <axis> without xyz; give its direction (e.g. xyz=\"0 0 1\"), or leave out the "
            "element for URDF's default (1, 0, 0)"
        )
    v = _vector(axis, "xyz", f"{where} axis")
    assert v is not None
    scale = float(np.max(np.abs(v)))
    if scale < sys.float_info.min:
        raise InvalidRobot(f"urdf: {where} has a zero axis ({text[:80]!r}); a movable joint needs a direction")
    v = v / scale
    v = v / math.sqrt(float(v @ v))
    axis.set("xyz", " ".join(repr(float(c)) for c in v))


def _check_tree(root: etree._Element, limits: UrdfLimits) -> tuple[dict[str, str], list[tuple[str, etree._Element]]]:
    """Counts, names, XInclude, origins and axes on the parsed XML, which is pruned to its kinematic and
    inertial elements (visuals, collisions, materials, transmissions, gazebo… never reach yourdfpy or
    Pinocchio, so their number costs only the lxml parse). Nothing has been built yet. Answers the joints whose
    ``<limit>`` had no lower or upper (joint → which), now 0 as urdfdom reads them, and the ``<collision>``
    elements taken out, with their links' names (read by :func:`app.registry.collision_shapes.urdf_source`)."""
    include = next(root.iter(*(f"{ns}*" for ns in _XINCLUDE)), None)
    if include is not None:
        raise InvalidRobot(f"urdf: <xi:{etree.QName(include).localname}> (XInclude) is not supported; send one file")
    root[:] = list(root.iterchildren(*_KEEP))
    collisions = [(link.get("name") or "", c) for link in root.iterchildren("link") for c in link.iterchildren("collision")]
    for child in root:
        child[:] = list(child.iterchildren(*_KEEP[str(child.tag)]))
    links, joints = root.findall("link"), root.findall("joint")
    if len(links) > limits.max_links:
        raise TooLarge(f"urdf has {len(links)} links; the limit (KINSERVE_MAX_LINKS) is {limits.max_links}")
    if len(joints) > limits.max_joints:
        raise TooLarge(f"urdf has {len(joints)} joints; the limit (KINSERVE_MAX_JOINTS) is {limits.max_joints}")
    movable = [j for j in joints if j.get("type") != "fixed" and j.find("mimic") is None]
    if len(movable) > limits.max_dof:
        raise TooLarge(
            f"urdf has {len(movable)} degrees of freedom (movable joints that are not mimic joints); "
            f"the limit (KINSERVE_MAX_DOF) is {limits.max_dof}, because Pinocchio's working memory grows like n³"
        )
    for element in (root, *links, *joints):
        name = element.get("name") or ""
        if len(name) > limits.max_name_chars:
            raise TooLarge(
                f"urdf: a <{element.tag}> name is {len(name)} characters ({name[:40]!r}…); "
                f"the limit (KINSERVE_MAX_NAME_CHARS) is {limits.max_name_chars}"
            )
    for link in links:
        if not link.get("name"):
            raise InvalidRobot(f"urdf: the <link> at line {link.sourceline} has no name attribute; every link needs one")
        _inertial(link)
    zero_bounds: dict[str, str] = {}
    for joint in joints:
        missing = _joint_elements(joint)
        if missing is not None and joint.find("mimic") is None:  # a mimic joint's 0/0 limits are no limits
            zero_bounds[joint.get("name") or ""] = missing
        where = f"joint {joint.get('name')!r}"
        for attr in ("xyz", "rpy"):
            _vector(joint.find("origin"), attr, f"{where} origin")
        for tag, attrs in _JOINT_NUMBERS.items():
            element = joint.find(tag)
            if element is not None:
                _scalars(element, where, attrs)
        if joint.get("type") != "fixed":
            _unit_axis(joint, where)
    return zero_bounds, collisions


def _joint_elements(joint: etree._Element) -> str | None:
    """What urdfdom requires of a ``<joint>``, in the service's words with the joint's name and line: a name, a
    known type, ``<parent link>`` and ``<child link>``, and for a revolute or prismatic joint a ``<limit>`` with
    ``effort`` and ``velocity`` (any ``<limit>`` needs those two). A revolute or prismatic ``<limit>`` without
    ``lower`` or ``upper`` (the URDF spec allows it) gets 0 for it, as urdfdom reads it; which ones, or None."""
    line, kind = joint.sourceline, joint.get("type")
    if not joint.get("name"):
        raise InvalidRobot(f"urdf: the <joint> at line {line} has no name attribute; every joint needs one")
    where = f"joint {joint.get('name')!r} (line {line})"
    if kind not in JOINT_TYPES | {"floating", "planar"}:
        raise InvalidRobot(f"urdf: {where} has unknown type {kind!r}; expected one of {sorted(JOINT_TYPES)}")
    for end in ("parent", "child"):
        element = joint.find(end)
        if element is None or not element.get("link"):
            raise InvalidRobot(f"urdf: {where} needs <{end} link=\"...\">, the name of its {end} link")
    limit = joint.find("limit")
    if limit is None:
        if kind in ("revolute", "prismatic"):
            raise InvalidRobot(
                f"urdf: {where} is {kind} and has no <limit>; a {kind} joint needs "
                '<limit lower="..." upper="..." effort="..." velocity="..."> (a joint without bounds is continuous)'
            )
        return None
    missing = [attr for attr in ("effort", "velocity") if limit.get(attr) is None]
    if missing:
        raise InvalidRobot(f"urdf: {where} <limit> has no {' and no '.join(missing)}; give {' and '.join(missing)}")
    bounds = [attr for attr in ("lower", "upper") if limit.get(attr) is None]
    if kind not in ("revolute", "prismatic") or not bounds:
        return None
    for attr in bounds:
        limit.set(attr, "0")  # as urdfdom reads it (and yourdfpy then accepts it)
    return " and ".join(bounds)


def _finite(values: np.ndarray | list[float] | None, what: str) -> None:
    if values is None:
        return
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidRobot(f"urdf: {what} must be finite numbers; got {arr.tolist()}")


def _check_structure(robot: yourdfpy.Robot) -> dict[str, int]:
    """What a kinematic tree needs and yourdfpy does not check; the order to build its joints in (joint name →
    position): Pinocchio's, depth first from the root link with siblings by joint name, except that a sibling
    whose subtree holds a mimic joint's leader goes before the one holding the mimic joint."""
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
        _finite(joint.origin, f"{where} origin")  # the axis was checked and made unit on the XML tree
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
    if not link_names:
        raise InvalidRobot("urdf defines no <link>; a robot needs at least one link and one movable joint")
    if len(roots) != 1:
        if not roots:
            raise InvalidRobot("urdf: every link has a parent, so the joints form a cycle; a URDF is a tree")
        raise InvalidRobot(f"urdf: {len(roots)} links have no parent ({', '.join(roots[:10])}); a URDF has exactly one root")
    children: dict[str, list[yourdfpy.Joint]] = {}
    for joint in sorted(robot.joints, key=lambda j: j.name):  # urdfdom's order: siblings by joint name
        children.setdefault(joint.parent, []).append(joint)
    reached = _build_order(roots[0], children, {})
    if len(reached) != len(robot.joints):  # the single root must reach every link: no cycles among the rest
        node = next(j.child for j in robot.joints if j.name not in reached)
        raise InvalidRobot(f"urdf: the joints form a cycle through link {node!r}; a URDF is a tree")
    _check_mimics(robot.joints)
    order = _build_order(roots[0], children, _sibling_precedence(robot.joints, roots[0], children))
    for link in robot.links:
        if link.inertial is not None:
            _finite(link.inertial.origin, f"link {link.name!r} inertial origin")
            _finite([link.inertial.mass or 0.0], f"link {link.name!r} mass")
            _finite(link.inertial.inertia, f"link {link.name!r} inertia")
            if (link.inertial.mass or 0.0) < 0:
                raise InvalidRobot(f"urdf: link {link.name!r} has mass {link.inertial.mass}; a mass is ≥ 0 kg")
    return order


def _build_order(root: str, children: dict[str, list[yourdfpy.Joint]], before: dict[str, set[str]]) -> dict[str, int]:
    """Joint name → position in a depth-first build order from the root link: siblings by joint name, except that
    a sibling goes after those that ``before`` names for it. Raises if ``before`` orders some siblings in a cycle."""
    order: dict[str, int] = {}
    stack = list(reversed(_siblings_in_order(root, children.get(root, []), before)))
    while stack:
        joint = stack.pop()
        order[joint.name] = len(order)
        stack.extend(reversed(_siblings_in_order(joint.child, children.get(joint.child, []), before)))
    return order


def _siblings_in_order(link: str, siblings: list[yourdfpy.Joint], before: dict[str, set[str]]) -> list[yourdfpy.Joint]:
    """``siblings`` (by joint name) reordered so that each comes after those ``before`` names for it."""
    names = {j.name for j in siblings}
    waiting = {j.name: before.get(j.name, set()) & names for j in siblings}
    if not any(waiting.values()):
        return siblings
    out: list[yourdfpy.Joint] = []
    while waiting:
        ready = next((j for j in siblings if j.name in waiting and not waiting[j.name]), None)
        if ready is None:
            stuck = sorted(waiting)
            raise InvalidRobot(
                f"urdf: the mimic joints below link {link!r} need each of the branches starting at joints "
                f"{', '.join(map(repr, stuck[:6]))} built before another (a leader before its mimic joints), "
                "which no build order can do"
            )
        out.append(ready)
        del waiting[ready.name]
        for names_left in waiting.values():
            names_left.discard(ready.name)
    return out


def _sibling_precedence(joints: list[yourdfpy.Joint], root: str, children: dict[str, list[yourdfpy.Joint]]) -> dict[str, set[str]]:
    """Sibling joint → the siblings that must be built before it, so that every mimic joint's leader comes before
    it (Pinocchio needs the leader's coordinate first): the branches holding the leader and the mimic joint meet
    at a link, and there the leader's goes first. A leader above its mimic joint always comes first; one below
    it never can (422)."""
    path: dict[str, tuple[str, ...]] = {}  # joint → the joints from the root down to it
    stack: list[tuple[yourdfpy.Joint, tuple[str, ...]]] = [(j, ()) for j in children.get(root, [])]
    while stack:
        joint, above = stack.pop()
        path[joint.name] = (*above, joint.name)
        stack.extend((j, path[joint.name]) for j in children.get(joint.child, []))
    before: dict[str, set[str]] = {}
    for joint in joints:
        if joint.mimic is None or joint.type == "fixed":
            continue
        follower, leader = path[joint.name], path[joint.mimic.joint]
        if joint.name in leader:
            raise InvalidRobot(
                f"urdf: joint {joint.name!r} mimics {joint.mimic.joint!r}, which is below it in the tree; "
                "a mimic joint needs its leader built first, so a leader must not move with its mimic joint"
            )
        if leader[-1] in follower:
            continue  # the leader is above: depth first builds it first
        split = next(i for i, (a, b) in enumerate(zip(follower, leader, strict=False)) if a != b)
        before.setdefault(follower[split], set()).add(leader[split])
    return before


def _check_mimics(joints: list[yourdfpy.Joint]) -> None:
    """Mimic joints Pinocchio can build: a movable target, not itself a mimic (no chains or cycles); continuous
    ones are built by angle (:func:`_continuous_by_angle`), so any pair of revolute and continuous joints is one."""
    by_name = {j.name: j for j in joints}
    for joint in joints:
        if joint.mimic is None or joint.type == "fixed":
            continue
        where, target = f"urdf: joint {joint.name!r} mimics", by_name[joint.mimic.joint]
        if target is joint:
            raise InvalidRobot(f"{where} itself; a mimic joint follows another joint")
        if target.type == "fixed":
            raise InvalidRobot(f"{where} {target.name!r}, which is fixed; a mimic target must be a movable joint")
        if target.mimic is not None:
            raise InvalidRobot(
                f"{where} {target.name!r}, which is itself a mimic joint (of {target.mimic.joint!r}); "
                "chains and cycles of mimic joints are not supported: mimic the joint that moves"
            )


def _continuous_by_angle(root: etree._Element, joints: list[yourdfpy.Joint]) -> frozenset[str]:
    """The continuous joints that mimic, or are mimicked by, another joint, rewritten in ``root`` as revolute
    joints with limits ±max double (unbounded: :func:`finite_limit` reads them as none), and their names.

    Pinocchio holds a continuous joint as (cos θ, sin θ), and a mimic joint of one takes a·atan2(sin θ, cos θ) + b:
    θ modulo 2π, wrong for a non-integer a once θ leaves (−π, π]; nor can a continuous joint mimic a revolute one
    or the reverse (a mimic joint needs its leader's size). Built by angle (nq = 1), the follower takes a·θ + b
    for every θ; the :class:`Robot` still calls them continuous (angles, no limits)."""
    leaders = {j.mimic.joint for j in joints if j.mimic is not None and j.type != "fixed"}
    names = frozenset(
        j.name for j in joints if j.type == "continuous" and (j.name in leaders or j.mimic is not None)
    )
    for element in root.iterchildren("joint"):
        if element.get("name") not in names:
            continue
        element.set("type", "revolute")
        limit = element.find("limit")
        if limit is None:  # urdfdom requires a revolute joint's <limit> with effort and velocity: none, as before
            limit = etree.SubElement(element, "limit", effort=_MAX_DOUBLE, velocity=_MAX_DOUBLE)
        limit.set("lower", f"-{_MAX_DOUBLE}")
        limit.set("upper", _MAX_DOUBLE)
    return names


def _mimic_limits(joints: list[yourdfpy.Joint]) -> tuple[MimicLimits, ...]:
    """The ``<limit>`` of every revolute or prismatic mimic joint, which Pinocchio drops (a mimic joint has no
    coordinate of its own). A continuous one has none; lower = upper = 0 is read as no limits, as on any joint
    (it is what Pinocchio holds for a joint without ``<limit>``)."""
    out = []
    for joint in joints:
        if joint.mimic is None or joint.type not in ("revolute", "prismatic") or joint.limit is None:
            continue
        lower = None if joint.limit.lower is None else finite_limit(float(joint.limit.lower))
        upper = None if joint.limit.upper is None else finite_limit(float(joint.limit.upper))
        if lower == upper == 0.0 or lower is upper is None:
            continue
        multiplier, offset = joint.mimic.multiplier, joint.mimic.offset
        out.append(
            MimicLimits(
                name=joint.name,
                leader=joint.mimic.joint,
                multiplier=1.0 if multiplier is None else float(multiplier),
                offset=0.0 if offset is None else float(offset),
                lower=-math.inf if lower is None else lower,
                upper=math.inf if upper is None else upper,
            )
        )
    return tuple(out)


def _mimic_joints(joints: list[yourdfpy.Joint]) -> tuple[MimicJoint, ...]:
    """Every movable mimic joint: what it follows, how, and whether it is an angle."""
    return tuple(
        MimicJoint(
            name=j.name,
            leader=j.mimic.joint,
            multiplier=1.0 if j.mimic.multiplier is None else float(j.mimic.multiplier),
            offset=0.0 if j.mimic.offset is None else float(j.mimic.offset),
            angular=j.type != "prismatic",
        )
        for j in joints
        if j.mimic is not None and j.type != "fixed"
    )


def _named_in_order(root: etree._Element, order: dict[str, int]) -> dict[str, str]:
    """Make Pinocchio build the joints in ``order``: when it is not Pinocchio's own (siblings by joint name), every
    joint of ``root`` (and every mimic reference) is renamed ``BUILD_NAME`` + its position, which sorts siblings
    so; the names given (new → old), to be put back on the model (:func:`_restore_names`)."""
    joints = list(root.iterchildren("joint"))
    siblings: dict[str | None, list[str]] = {}
    for element in joints:
        parent = element.find("parent")
        siblings.setdefault(None if parent is None else parent.get("link"), []).append(element.get("name") or "")
    if all(sorted(names) == sorted(names, key=order.__getitem__) for names in siblings.values()):
        return {}
    new = {name: f"{BUILD_NAME}{position:06d}" for name, position in order.items()}
    for element in joints:
        element.set("name", new[element.get("name") or ""])
        mimic = element.find("mimic")
        if mimic is not None and mimic.get("joint") in new:
            mimic.set("joint", new[mimic.get("joint") or ""])
    return {v: k for k, v in new.items()}


def _restore_names(model: pin.Model, renamed: dict[str, str]) -> None:
    """Give the joints, and their frames, of a model built by :func:`_named_in_order` their own names back."""
    if not renamed:
        return
    for index, name in enumerate(model.names):
        model.names[index] = renamed.get(name, name)
    for frame in model.frames:
        if frame.type in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT) and frame.name in renamed:
            frame.name = renamed[frame.name]


INERTIA_FLOOR = 1e-12  # kg·m²: a negative eigenvalue this small is rounding whatever the inertia's scale (a 1 mg point at 1 mm)


def physical_inertias(model: pin.Model) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Check each body's rotational inertia about its centre of mass (the links a joint moves, merged as Pinocchio
    builds them): a negative eigenvalue within rounding (SYMMETRY_TOL × its scale, or INERTIA_FLOOR) is set to
    zero in ``model``, said in a warning; moments that break the triangle inequality (no rigid body has them)
    are kept, said in a warning; a negative eigenvalue beyond rounding makes the body indefinite. Answers
    (warnings, indefinite), a sentence per body each."""
    warnings: list[str] = []
    indefinite: list[str] = []
    for j in range(1, model.njoints):
        body = model.inertias[j]
        if body.mass <= 0:
            continue
        inertia = np.asarray(body.inertia, dtype=float)
        moments = np.linalg.eigvalsh((inertia + inertia.T) / 2)
        tolerance = max(SYMMETRY_TOL * float(np.abs(moments).max()), INERTIA_FLOOR)
        links = [f.name for f in model.frames if f.parentJoint == j and f.type == pin.FrameType.BODY]
        where = f"link {links[0]!r}" if len(links) == 1 else f"the links {', '.join(map(repr, links))} (one body)"
        shown = ", ".join(f"{m:.6g}" for m in moments)
        if moments[0] < -tolerance:
            indefinite.append(f"{where}: principal moments [{shown}] kg·m²")
        elif moments[0] < 0:
            model.inertias[j] = pin.Inertia(body.mass, body.lever, nearest_inertia(inertia))
            warnings.append(f"{where}: a rounding-sized negative principal moment ({moments[0]:.3g} kg·m²) of its inertia was set to 0")
        elif moments[0] + moments[1] < moments[2] - tolerance:
            warnings.append(
                f"{where}: principal moments [{shown}] kg·m² break the triangle inequality (no rigid body has them); "
                "the dynamics routes use them as given"
            )
    return tuple(warnings), tuple(indefinite)


def pinocchio_reason(exc: Exception) -> str:
    """The 'message' and 'hint' of a Pinocchio exception, without C++ file paths and signatures."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    keep = [line for line in lines if line.startswith(("message:", "hint:"))]
    picked = [lines[i + 1] for i, line in enumerate(lines[:-1]) if line in ("message:", "hint:")]
    text = "; ".join(picked or [k.split(":", 1)[1].strip() for k in keep if ":" in k] or lines[-1:] or [type(exc).__name__])
    return text[:300]


def _read_srdf(text: str | bytes, joints: list[yourdfpy.Joint], dofs: list[str], limits: UrdfLimits) -> Srdf:
    """The SRDF, within the size a URDF may have."""
    size = len(text) if isinstance(text, bytes) else len(text.encode("utf-8", "surrogatepass"))
    if size > limits.max_bytes:
        raise TooLarge(f"srdf is {size} bytes; the limit (KINSERVE_MAX_URDF_BYTES) is {limits.max_bytes}")
    return read_srdf(text, joints, dofs)


def _group_locks(semantic: Srdf | None, group: str, dofs: list[str]) -> dict[str, float]:
    """The locks that keep only ``group``'s joints free: every other degree of freedom at its value in the SRDF's
    ``default`` state (whatever group that state is of), else 0."""
    if semantic is None:
        raise InvalidRobot("group names a group of an SRDF: send the robot's srdf with it")
    if group not in semantic.groups:
        close = close_matches(group, list(semantic.groups))
        raise InvalidRobot(f"group {group[:200]!r} is not a group of the srdf; its groups: {', '.join(map(repr, close or list(semantic.groups)[:20]))}")
    free = set(semantic.groups[group])
    if not free:
        raise InvalidRobot(f"srdf group {group!r} has no movable joint: there would be nothing to move")
    default = semantic.named_poses().get("default", {})
    return {joint: default.get(joint, 0.0) for joint in dofs if joint not in free}


def build_urdf_robot(
    text: str | bytes,
    *,
    name: str | None = None,
    tip_frame: str | None = None,
    limits: UrdfLimits = UrdfLimits(),
    locked_joints: Mapping[str, float] | None = None,
    srdf: str | bytes | None = None,
    group: str | None = None,
    meshes: MeshResolver | None = None,
    disabled_pairs: Sequence[tuple[str, str]] | None = None,
) -> Robot:
    """Validate a URDF document and build its :class:`Robot`, with ``locked_joints`` fixed at their values
    (:mod:`app.registry.locking`), and its ``srdf`` (:mod:`app.registry.srdf`): with ``group``, every joint
    outside that group is locked at its value in the SRDF's ``default`` state, else 0; without ``tip_frame``,
    an end effector's parent link is the tip. Its collision shapes (:mod:`app.registry.collision_shapes`) read
    mesh files through ``meshes`` only; the pairs the SRDF disables are ``srdf``'s, else ``disabled_pairs`` (a
    built-in's shipped SRDF). Raises :class:`InvalidRobot` with the reason."""
    size = len(text) if isinstance(text, bytes) else len(text.encode("utf-8", "surrogatepass"))
    if size > limits.max_bytes:
        raise TooLarge(f"urdf is {size} bytes; the limit (KINSERVE_MAX_URDF_BYTES) is {limits.max_bytes}")
    root = read_xml(text)
    zero_bounds, collisions = _check_tree(root, limits)
    try:
        parsed = yourdfpy.URDF(
            robot=yourdfpy.URDF._parse_robot(root), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except (ValueError, TypeError, KeyError, AttributeError, IndexError) as exc:
        raise InvalidRobot(f"urdf could not be read: {exc}") from None
    if not parsed.validate(validation_fn=lambda errors: not errors):
        reasons = "; ".join(str(e) for e in parsed._errors[:5])
        raise InvalidRobot(f"urdf is incomplete: {reasons}")
    order = _check_structure(parsed.robot)
    if not any(j.type != "fixed" for j in parsed.robot.joints):
        raise InvalidRobot("urdf has no movable joint (revolute, continuous or prismatic): there is nothing to move")
    dofs = sorted((j.name for j in parsed.robot.joints if j.type != "fixed" and j.mimic is None), key=order.__getitem__)
    semantic = None if srdf is None else _read_srdf(srdf, parsed.robot.joints, dofs, limits)
    by_group = {} if group is None else _group_locks(semantic, group, dofs)
    locked = locking.locks(parsed.robot.joints, {**by_group, **(locked_joints or {})}, frozenset(zero_bounds), by_group.keys())
    joints = [j for j in parsed.robot.joints if j.mimic is None or j.mimic.joint not in locked]  # the mimic pairs kept
    locking.unmimic(root, {j.name for j in parsed.robot.joints if j not in joints})
    continuous = _continuous_by_angle(root, joints)
    renamed = _named_in_order(root, order)
    try:
        model = pin.buildModelFromXML(etree.tostring(root, encoding="unicode"), mimic=True)
    except (RuntimeError, ValueError) as exc:
        reason = pinocchio_reason(exc)
        for new, old in renamed.items():
            reason = reason.replace(new, old)
        raise InvalidRobot(f"urdf was rejected by Pinocchio's URDF parser: {reason}") from None
    _restore_names(model, renamed)
    if locked:
        model = locking.reduced(model, locked)
        if model.nv == 0:
            raise InvalidRobot("locked_joints locks every movable joint: there is nothing left to move")
    inertia_warnings, indefinite = physical_inertias(model)
    if tip_frame is None and semantic is not None:
        tip_frame = semantic.tip(group)
    robot = Robot(
        model,
        name=name or parsed.robot.name,
        source="urdf",
        tip_frame=tip_frame,
        mimic_limits=_mimic_limits(joints),
        mimic_joints=_mimic_joints(joints),
        continuous=continuous - locked.keys(),
        held_at_zero=frozenset(zero_bounds) - locked.keys(),
        warnings=tuple(
            f"joint {joint!r}: its <limit> has no {which}, read as 0 as urdfdom reads it, so IK with joint_limits holds "
            "the joint at 0 (FK and Jacobians take any value); pass joint_limits: false, or give the file lower and upper"
            for joint, which in zero_bounds.items()
            if joint not in locked
        )
        + inertia_warnings,
        indefinite_inertias=indefinite,
        locked_joints=locked,
        groups={} if semantic is None else semantic.groups,
        named_poses={} if semantic is None else semantic.named_poses(),
        collision_source=urdf_source(
            collisions, meshes, semantic.disabled_collisions if semantic is not None else disabled_pairs, limits.max_collision_pairs
        ),
    )
    Limits.of(robot)  # 422 now if the mimic joints' limits leave a joint no value (IK would answer it on every target)
    return robot
