"""Denavit–Hartenberg tables → ``pin.Model`` (one RZ or PZ joint per row).

Placement of joint i in joint i−1's frame (the constant parts of the row; θ is
constant only for prismatic rows, d only for revolute rows):

- modified (Craig): Rx(αᵢ₋₁)·Tx(aᵢ₋₁)·Rz(θᵢ)·Tz(dᵢ), row i holding αᵢ₋₁, aᵢ₋₁;
- standard: Tx(aᵢ₋₁)·Rx(αᵢ₋₁)·Rz(θᵢ)·Tz(dᵢ), and link frame i = joint i ·
  Tx(aᵢ)·Rx(αᵢ).

Frames: ``base`` (the base pose in the world), ``link1``…``linkN`` (the
textbook's link frames {i}) and ``tool`` = linkN·tool. Joints are ``joint1``…
``jointN``. These placements match the Robotics Toolbox's ``fkine``/``jacob0``.

Inertial data (optional ``m``, ``r``, ``I`` per row, Corke's ``Link``) is
given in link frame {i}: the body of joint i carries it at the placement of
{i} in the joint frame, Tx(aᵢ)·Rx(αᵢ) for the standard convention (identity
for the modified one, where {i} is the joint frame). A row without ``m`` is a
massless link.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import InvalidRobot, KinserveError
from ..kinematics.robot import Robot
from ..kinematics.spatial import matrix_from_pose
from .collision_shapes import dh_source
from .sources import DHLink, DHTable


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


def _link_inertia(link: DHLink) -> pin.Inertia:
    """The link's spatial inertia in link frame {i}: mass m, centre of mass r, inertia I about it."""
    if link.m is None:
        return pin.Inertia.Zero()
    com = np.zeros(3) if link.r is None else np.asarray(link.r, dtype=float)
    return pin.Inertia(float(link.m), com, link.inertia_matrix())


def build_dh_robot(table: DHTable, max_collision_pairs: int = 10_000) -> Robot:
    """Build the :class:`Robot` of a validated DH table (the contract's ``dh`` object), with a capsule along
    each link (:func:`app.registry.collision_shapes.dh_source`)."""
    try:
        base = matrix_from_pose(None if table.base is None else table.base.model_dump(), "dh.base")
        tool = matrix_from_pose(None if table.tool is None else table.tool.model_dump(), "dh.tool")
    except KinserveError as exc:
        raise InvalidRobot(exc.message) from None

    model = pin.Model()
    model.name = table.name
    base_frame = model.addFrame(pin.Frame("base", 0, 0, _se3(base), pin.FrameType.OP_FRAME))
    parent_joint, parent_frame, carry = 0, base_frame, base
    for i, link in enumerate(table.links, start=1):
        theta, d = link.theta, link.d
        if link.type == "revolute":
            theta += link.offset
        else:
            d += link.offset
        lower, upper = (-np.inf, np.inf) if link.qlim is None else link.qlim
        screw = pin.SE3(pin.utils.rotate("z", theta), np.array([0.0, 0.0, d]))
        if table.convention == "modified":
            fixed = _se3(carry) * pin.SE3(pin.utils.rotate("x", link.alpha), np.zeros(3))
            fixed = fixed * pin.SE3(np.eye(3), np.array([link.a, 0.0, 0.0])) * screw
            after = np.eye(4)
        else:
            fixed = _se3(carry) * screw
            after = (
                pin.SE3(np.eye(3), np.array([link.a, 0.0, 0.0])) * pin.SE3(pin.utils.rotate("x", link.alpha), np.zeros(3))
            ).homogeneous
        joint_model = pin.JointModelRZ() if link.type == "revolute" else pin.JointModelPZ()
        unlimited = np.array([np.inf])  # effort and velocity: a DH table says nothing of them
        jid = model.addJoint(
            parent_joint, joint_model, fixed, f"joint{i}", unlimited, unlimited, np.array([lower]), np.array([upper])
        )
        model.appendBodyToJoint(jid, _link_inertia(link), _se3(after))
        parent_frame = model.addFrame(pin.Frame(f"link{i}", jid, parent_frame, _se3(after), pin.FrameType.OP_FRAME))
        parent_joint, carry = jid, after
    model.addFrame(pin.Frame("tool", parent_joint, parent_frame, _se3(carry @ tool), pin.FrameType.OP_FRAME))
    return Robot(model, name=table.name, source="dh", tip_frame="tool", collision_source=dh_source(table, max_collision_pairs))
