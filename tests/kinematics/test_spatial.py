"""Pose conversions and 6×6 maps of the kinematics layer against the reference module."""

from __future__ import annotations

import numpy as np
import pytest

from app.errors import InvalidInput
from app.kinematics.spatial import matrix_from_pose, pose_outputs, quaternions_from_rotations, twist_matrix, wrench_matrix
from app.reference import rotations, transforms


def random_rotations(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    Rs = [rotations.rot_axis(rng.normal(size=3), rng.uniform(-np.pi, np.pi)) for _ in range(n)]
    # every Shepperd branch: near-identity and half-turns about each axis
    Rs += [np.eye(3), rotations.rotx(np.pi), rotations.roty(np.pi), rotations.rotz(np.pi), rotations.rotx(np.pi - 1e-9)]
    return np.array(Rs)


@pytest.mark.parametrize("n", [200, 3])  # the vectorised path and the small-batch path
def test_quaternions_match_reference_on_every_branch(n: int) -> None:
    Rs = random_rotations(n)
    Q = quaternions_from_rotations(Rs)
    for R, q in zip(Rs, Q, strict=True):
        np.testing.assert_allclose(rotations.matrix_from_quaternion(q), R, atol=1e-12)
        np.testing.assert_allclose(q, rotations.quaternion_from_matrix(R), atol=1e-12)
        assert q[3] >= 0


def test_pose_outputs_are_consistent() -> None:
    Rs = random_rotations(20, 1)
    T = np.array([rotations.homogeneous(R, [1, 2, 3]) for R in Rs])
    for pose, Tb in zip(pose_outputs(T), T, strict=True):
        np.testing.assert_allclose(rotations.matrix_from_angles("rpy", pose["rpy"]), Tb[:3, :3], atol=1e-12)


def test_pose_inputs_all_forms_agree() -> None:
    R = rotations.matrix_from_angles("rpy", [0.1, -0.2, 0.3])
    q = rotations.quaternion_from_matrix(R)
    T = rotations.homogeneous(R, [1, 2, 3])
    for spec in (
        {"matrix": T.tolist()},
        {"translation": [1, 2, 3], "rotation": R.tolist()},
        {"translation": [1, 2, 3], "quaternion": q.tolist()},
        {"translation": [1, 2, 3], "rpy": [0.1, -0.2, 0.3]},
    ):
        np.testing.assert_allclose(matrix_from_pose(spec), T, atol=1e-12)
    np.testing.assert_allclose(matrix_from_pose({"rpy": [0, 0, 0]}), np.eye(4))


@pytest.mark.parametrize(
    "spec",
    [
        {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]},
        {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]},
        {"quaternion": [0, 0, 0, 2]},
        {"translation": [0, 0]},
        {"matrix": np.eye(4).tolist(), "translation": [0, 0, 0]},
        {"rpy": [0, 0, 0], "quaternion": [0, 0, 0, 1]},
        {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]},
    ],
)
def test_bad_poses_are_refused(spec: dict) -> None:
    with pytest.raises(InvalidInput):
        matrix_from_pose(spec)


def test_twist_and_wrench_maps_match_craig() -> None:
    for R in random_rotations(20, 2):
        T = rotations.homogeneous(R, np.random.default_rng(3).normal(size=3))
        np.testing.assert_allclose(twist_matrix(T, "rigid"), transforms.velocity_transform(T), atol=1e-12)
        np.testing.assert_allclose(wrench_matrix(T, "rigid"), transforms.force_transform(T), atol=1e-12)
        np.testing.assert_allclose(twist_matrix(T, "rotate"), transforms.rotation_transform(T), atol=1e-12)
        np.testing.assert_allclose(wrench_matrix(T, "rotate"), transforms.rotation_transform(T), atol=1e-12)


@pytest.mark.parametrize("pitch_sign", [1.0, -1.0])
@pytest.mark.parametrize("gap", [0.0, 1e-16, 1e-15, 1e-14, 1e-12, 1e-9, 1e-7, 1e-4])
def test_rpy_at_and_near_gimbal_lock_reproduce_the_rotation(pitch_sign: float, gap: float) -> None:
    """One RPY extraction serves poses and the analytical Jacobian; at pitch = ±π/2 (and within 1e-15 … 1e-4
    of it) the angles it gives must still rebuild R, and pitch must be right."""
    from app.kinematics import orientation
    from app.kinematics.spatial import rpy_from_rotations

    for roll, yaw in [(0.3, -1.1), (-2.0, 2.5), (0.0, 0.7), (1.2, 0.0)]:
        pitch = pitch_sign * (np.pi / 2 - gap)
        R = rotations.matrix_from_angles("rpy", [roll, pitch, yaw])
        for rpy in (rpy_from_rotations(R), rpy_from_rotations(R[None])[0], orientation.angles("rpy", R)):
            np.testing.assert_allclose(rotations.matrix_from_angles("rpy", rpy), R, atol=1e-12)
            assert abs(rpy[1] - pitch) < 1e-7
        if gap >= 1e-4:  # well away from the lock the three angles themselves come back
            np.testing.assert_allclose(rpy_from_rotations(R), [roll, pitch, yaw], atol=1e-9)
    poses = pose_outputs(np.array([rotations.homogeneous(rotations.roty(pitch_sign * np.pi / 2) @ rotations.rotx(0.4))]))
    np.testing.assert_allclose(
        rotations.matrix_from_angles("rpy", poses[0]["rpy"]), rotations.roty(pitch_sign * np.pi / 2) @ rotations.rotx(0.4), atol=1e-12
    )
