"""Pinocchio-backed answers against the textbook reference on every built-in robot.

For each robot (DH and URDF, chains and trees, continuous and mimic joints),
at 20 seeded random configurations, for the tip and a spread of other frames:
poses, Jacobians in world / local / spatial / expressed_in, tool points, and
the two reference algorithms against each other. Tolerance 1e-9.

Every built-in means every one: the 7 DH tables, the 16 curated arms, the panda_arm variant and the 48 other example-robot-data robots
(trees of up to 48 joints; about a minute more than the 23 alone on 2 cores: the reference is plain Python).
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from app.kinematics import queries
from app.kinematics.jacobians import FrameQuery
from app.reference import chain as rc
from app.reference.numeric import first_order_difference_jacobian

from .conftest import BUILTINS, builtin, random_q, reference_chain, sample_frames

N_CONFIGS = 20
TOL = 1e-9


def _blkdiag(R: np.ndarray) -> np.ndarray:
    out = np.zeros((6, 6))
    out[:3, :3] = out[3:, 3:] = R
    return out


@pytest.mark.parametrize("name", BUILTINS)
def test_poses_and_jacobians_match_reference(name: str) -> None:
    robot = builtin(name)
    chain = reference_chain(name)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    frames = sample_frames(robot)
    other = frames[-1]
    point = np.array([0.05, -0.02, 0.1])
    Q = np.array([random_q(robot, rng) for _ in range(N_CONFIGS)])
    for fname in frames:
        fid = robot.frame_id(fname)
        poses = queries.frame_poses(robot, Q, [fid, robot.frame_id(other)])
        world = queries.jacobians(robot, Q, FrameQuery(fid, "world")).J
        local = queries.jacobians(robot, Q, FrameQuery(fid, "local")).J
        spatial = queries.jacobians(robot, Q, FrameQuery(fid, "spatial")).J
        in_other = queries.jacobians(robot, Q, FrameQuery(fid, "world", expressed_in_id=robot.frame_id(other))).J
        tool_point = queries.jacobians(robot, Q, FrameQuery(fid, "world", point=point)).J
        tool_point_local = queries.jacobians(robot, Q, FrameQuery(fid, "local", point=point)).J
        for b, q in enumerate(Q):
            fk = rc.forward_kinematics(chain, q)
            np.testing.assert_allclose(poses[b, 0], fk[fname], atol=TOL, err_msg=f"{name} {fname} pose")
            J0 = rc.geometric_jacobian(chain, q, fname)
            JN, J0_prop = rc.velocity_propagation_jacobian(chain, q, fname)
            np.testing.assert_allclose(J0_prop, J0, atol=TOL, err_msg="reference: propagation vs z×(p−p)")
            np.testing.assert_allclose(world[b], J0, atol=TOL, err_msg=f"{name} {fname} world")
            np.testing.assert_allclose(local[b], JN, atol=TOL, err_msg=f"{name} {fname} local")
            np.testing.assert_allclose(
                spatial[b], rc.spatial_jacobian(chain, q, fname), atol=TOL, err_msg=f"{name} {fname} spatial"
            )
            R_WA = fk[other][:3, :3]
            np.testing.assert_allclose(in_other[b], _blkdiag(R_WA.T) @ J0, atol=TOL, err_msg=f"{name} {fname} in {other}")
            np.testing.assert_allclose(tool_point[b], rc.geometric_jacobian(chain, q, fname, point), atol=TOL, err_msg="point")
            JN_point, _ = rc.velocity_propagation_jacobian(chain, q, fname, point)
            np.testing.assert_allclose(tool_point_local[b], JN_point, atol=TOL, err_msg="point, local")


@pytest.mark.parametrize("name", BUILTINS)
def test_tip_jacobian_matches_finite_differences(name: str) -> None:
    """The first-order-difference Jacobian (central, δ = 1e-6) of Corke's seed, on the reference FK."""
    robot = builtin(name)
    chain = reference_chain(name)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = random_q(robot, rng)
        J = queries.jacobians(robot, q[None], FrameQuery(robot.frame_id(robot.tip_frame))).J[0]
        Jfd = first_order_difference_jacobian(lambda x: rc.forward_kinematics(chain, x)[robot.tip_frame], q, central=True)
        np.testing.assert_allclose(J, Jfd, atol=1e-7)


def test_the_suite_covers_every_joint_kind() -> None:
    kinds = {j.type for name in BUILTINS for j in builtin(name).joints}
    assert kinds == {"revolute", "continuous", "prismatic"}
    assert any(builtin(n).model.nq > builtin(n).dof for n in BUILTINS), "a continuous joint (nq = 2)"
    assert any(j.nv == 0 for n in BUILTINS for j in builtin(n).model.joints[1:]), "a mimic joint"
    conventions = {reference_chain(n).joints[0].kind for n in BUILTINS}
    assert "prismatic" in conventions  # p8 starts with a prismatic axis
