"""Denavit–Hartenberg tables → ``pin.Model`` (one RZ or PZ joint per row).

Placement of joint i in joint i−1's frame (the constant parts of the row; θ is
constant only for prismatic rows, d only for revolute rows):

- modified (Craig): Rx(αᵢ₋₁)·Tx(aᵢ₋₁)·Rz(θᵢ)·Tz(dᵢ), row i holding αᵢ₋₁, aᵢ₋₁;
- standard: Tx(aᵢ₋₁)·Rx(αᵢ₋₁)·Rz(θᵢ)·Tz(dᵢ), and link frame i = joint i ·
  Tx(aᵢ)·Rx(αᵢ).

Frames: ``base`` (the base pose in the world), ``link1``…``linkN`` (the
textbook's link frames {i}) and ``tool`` = linkN·tool. Joints are ``joint1``…
``jointN``. These placements match the Robotics Toolbox's ``fkine``/``jacob0``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import InvalidRobot, KinserveError
from ..kinematics.robot import Robot
from ..kinematics.spatial import matrix_from_pose

MAX_DH_LINKS = 64


def _number(link: Mapping[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = link.get(key, default)
    if value is None:
        raise InvalidRobot(f"{where}.{key} is required (a number)")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidRobot(f"{where}.{key} must be a number; got {value!r}")
    if not math.isfinite(value):
        raise InvalidRobot(f"{where}.{key} must be finite; got {value!r}")
    return float(value)


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


def build_dh_robot(table: Mapping[str, Any], source: str = "dh", description: str = "") -> Robot:
    """Validate a DH table (the contract's ``dh`` object) and build its :class:`Robot`."""
    name = table.get("name")
    if not isinstance(name, str) or not name.strip():
        raise InvalidRobot("dh.name must be a non-empty string")
    convention = table.get("convention", "standard")
    if convention not in ("standard", "modified"):
        raise InvalidRobot(f"dh.convention must be 'standard' or 'modified'; got {convention!r}")
    links = table.get("links")
    if not isinstance(links, list) or not links:
        raise InvalidRobot("dh.links must be a non-empty list of links")
    if len(links) > MAX_DH_LINKS:
        raise InvalidRobot(f"dh.links has {len(links)} links; at most {MAX_DH_LINKS} are accepted")
    try:
        base = matrix_from_pose(table.get("base"), "dh.base")
        tool = matrix_from_pose(table.get("tool"), "dh.tool")
    except KinserveError as exc:
        raise InvalidRobot(exc.message) from None

    model = pin.Model()
    model.name = name
    base_frame = model.addFrame(pin.Frame("base", 0, 0, _se3(base), pin.FrameType.OP_FRAME))
    parent_joint, parent_frame, carry = 0, base_frame, base
    for i, link in enumerate(links, start=1):
        where = f"dh.links[{i - 1}]"
        if not isinstance(link, Mapping):
            raise InvalidRobot(f"{where} must be an object with type, a, alpha, d, theta")
        kind = link.get("type", "revolute")
        if kind not in ("revolute", "prismatic"):
            raise InvalidRobot(f"{where}.type must be 'revolute' or 'prismatic'; got {kind!r}")
        a, alpha = _number(link, "a", where), _number(link, "alpha", where)
        d, theta = _number(link, "d", where), _number(link, "theta", where, 0.0)
        offset = _number(link, "offset", where, 0.0)
        if kind == "revolute":
            theta += offset
        else:
            d += offset
        lower, upper = -np.inf, np.inf
        qlim = link.get("qlim")
        if qlim is not None:
            if not isinstance(qlim, (list, tuple)) or len(qlim) != 2:
                raise InvalidRobot(f"{where}.qlim must be [lower, upper]; got {qlim!r}")
            lower = _number({"lo": qlim[0]}, "lo", f"{where}.qlim[0]")
            upper = _number({"hi": qlim[1]}, "hi", f"{where}.qlim[1]")
            if not lower < upper:
                raise InvalidRobot(f"{where}.qlim must have lower < upper; got {list(qlim)}")
        screw = pin.SE3(pin.utils.rotate("z", theta), np.array([0.0, 0.0, d]))
        if convention == "modified":
            fixed = _se3(carry) * pin.SE3(pin.utils.rotate("x", alpha), np.zeros(3))
            fixed = fixed * pin.SE3(np.eye(3), np.array([a, 0.0, 0.0])) * screw
            after = np.eye(4)
        else:
            fixed = _se3(carry) * screw
            after = (pin.SE3(np.eye(3), np.array([a, 0.0, 0.0])) * pin.SE3(pin.utils.rotate("x", alpha), np.zeros(3))).homogeneous
        joint_model = pin.JointModelRZ() if kind == "revolute" else pin.JointModelPZ()
        big = np.array([1e10])
        jid = model.addJoint(
            parent_joint,
            joint_model,
            fixed,
            f"joint{i}",
            big,
            big,
            np.array([max(lower, -1e10)]),
            np.array([min(upper, 1e10)]),
        )
        model.appendBodyToJoint(jid, pin.Inertia.Zero(), pin.SE3.Identity())
        parent_frame = model.addFrame(pin.Frame(f"link{i}", jid, parent_frame, _se3(after), pin.FrameType.OP_FRAME))
        parent_joint, carry = jid, after
    model.addFrame(pin.Frame("tool", parent_joint, parent_frame, _se3(carry @ tool), pin.FrameType.OP_FRAME))
    return Robot(model, name=name, source=source, tip_frame="tool", description=description)
