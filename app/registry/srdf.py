"""An SRDF (MoveIt's semantic robot description) read against its URDF: groups, named poses, end effectors and the
link pairs whose collisions are disabled.

A group's joints are, as MoveIt reads them: its ``<joint name>``s, the joint above each ``<link name>``, the joints
from ``<chain base_link tip_link>``'s base down to its tip, and those of its ``<group name>`` subgroups; only
movable joints are kept, in the order ``q`` takes them. A ``<group_state>`` gives joint values (rad or m) by name;
joints with several values (a floating base) or that are no degree of freedom are left out. At most
``MAX_GROUPS`` groups and ``MAX_STATES`` states (413), since the summary lists each. Every name must be the URDF's (422 naming it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import yourdfpy

from ..errors import InvalidRobot, TooLarge
from .xmlread import read_xml

MAX_GROUPS = 32  # groups an SRDF may define (each is listed in the summary with its joints; subgroups nest no deeper)
MAX_STATES = 32  # group states an SRDF may define (each is listed in the summary as a named pose)


@dataclass(frozen=True)
class Srdf:
    """What the service reads from an SRDF (names are the URDF's)."""

    groups: dict[str, list[str]] = field(default_factory=dict)  # group → its movable joints
    states: list[tuple[str, str, dict[str, float]]] = field(default_factory=list)  # (name, group, joint → value)
    end_effectors: list[tuple[str, str, str | None]] = field(default_factory=list)  # (name, parent_link, parent_group)
    disabled_collisions: list[tuple[str, str]] = field(default_factory=list)  # link pairs

    def named_poses(self) -> dict[str, dict[str, float]]:
        """Each group state by name (states of one name in several groups merged)."""
        out: dict[str, dict[str, float]] = {}
        for name, _, values in self.states:
            out.setdefault(name, {}).update(values)
        return out

    def tip(self, group: str | None) -> str | None:
        """The parent link of ``group``'s end effector, else of the first one; None without end effectors."""
        chosen = [link for _, link, parent in self.end_effectors if group is not None and parent == group]
        links = chosen or [link for _, link, _ in self.end_effectors]
        return links[0] if links else None


def read_srdf(text: str | bytes, joints: list[yourdfpy.Joint], order: list[str]) -> Srdf:
    """``text`` read against the URDF's ``joints``; ``order``: the movable joints in the order of ``q``."""
    root = read_xml(text, "srdf")
    by_name = {j.name: j for j in joints}
    above = {j.child: j for j in joints}  # link → the joint above it
    elements = {g.get("name") or "": g for g in root.iterchildren("group")}
    states_given = sum(1 for _ in root.iterchildren("group_state"))
    for what, count, limit in (("groups", len(elements), MAX_GROUPS), ("group states", states_given, MAX_STATES)):
        if count > limit:
            raise TooLarge(f"srdf has {count} {what}; at most {limit} are read (each is listed in the robot's summary)")
    dof_set = set(order)

    def link_joint(link: str, where: str) -> yourdfpy.Joint | None:
        if link not in above and link not in {j.parent for j in joints}:
            raise InvalidRobot(f"srdf: {where} names link {link[:200]!r}, which the URDF does not have")
        return above.get(link)

    resolved: dict[str, set[str]] = {}

    def group_joints(name: str, seen: tuple[str, ...]) -> set[str]:
        if name in resolved:
            return resolved[name]
        if name in seen:
            raise InvalidRobot(f"srdf: group {name[:200]!r} contains itself (through {' → '.join(s[:40] for s in seen[-5:])})")
        element = elements.get(name)
        if element is None:
            raise InvalidRobot(f"srdf: group {seen[-1][:200]!r} names subgroup {name[:200]!r}, which the SRDF does not define")
        where = f"group {name!r}"
        out: set[str] = set()
        for joint in element.iterchildren("joint"):
            if joint.get("name") not in by_name:
                raise InvalidRobot(f"srdf: {where} names joint {(joint.get('name') or '')[:200]!r}, which the URDF does not have")
            out.add(joint.get("name") or "")
        for link in element.iterchildren("link"):
            found = link_joint(link.get("name") or "", where)
            if found is not None:
                out.add(found.name)
        for chain in element.iterchildren("chain"):
            base, tip = chain.get("base_link") or "", chain.get("tip_link") or ""
            link_joint(base, where)
            node, path = tip, []
            while node != base:
                joint = link_joint(node, where)
                if joint is None:
                    raise InvalidRobot(f"srdf: {where}'s chain: link {base!r} is not above link {tip!r}")
                path.append(joint.name)
                node = joint.parent
            out.update(path)
        for sub in element.iterchildren("group"):
            out |= group_joints(sub.get("name") or "", (*seen, name))
        resolved[name] = out
        return out

    groups = {name: [j for j in order if j in group_joints(name, ())] for name in elements}
    states = []
    for state in root.iterchildren("group_state"):
        name, group = state.get("name") or "", state.get("group") or ""
        values: dict[str, float] = {}
        for joint in state.iterchildren("joint"):
            jname, parts = joint.get("name") or "", (joint.get("value") or "").split()
            if jname not in by_name:
                raise InvalidRobot(f"srdf: group_state {name!r} names joint {jname[:200]!r}, which the URDF does not have")
            if len(parts) != 1 or jname not in dof_set:
                continue  # a floating base's several values, or a joint that is no degree of freedom (fixed, mimic)
            try:
                value = float(parts[0])
            except ValueError:
                raise InvalidRobot(f"srdf: group_state {name!r} joint {jname!r} value must be a number; got {parts[0][:40]!r}") from None
            if value != value or value in (float("inf"), float("-inf")):
                raise InvalidRobot(f"srdf: group_state {name!r} joint {jname!r} value must be finite; got {parts[0][:40]!r}")
            values[jname] = value
        states.append((name, group, values))
    effectors = []
    for effector in root.iterchildren("end_effector"):
        link = effector.get("parent_link") or ""
        link_joint(link, f"end_effector {effector.get('name')!r}")
        effectors.append((effector.get("name") or "", link, effector.get("parent_group")))
    disabled = [(d.get("link1") or "", d.get("link2") or "") for d in root.iterchildren("disable_collisions")]
    return Srdf(groups, states, effectors, disabled)


def disabled_pairs(text: str | bytes) -> list[tuple[str, str]]:
    """The ``<disable_collisions>`` link pairs of an SRDF (a built-in's shipped file: nothing else is read)."""
    root = read_xml(text, "srdf")
    return [(d.get("link1") or "", d.get("link2") or "") for d in root.iterchildren("disable_collisions")]
