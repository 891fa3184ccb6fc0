"""The reference module against the seeds' worked examples (Craig ch. 5, Siciliano ch. 3, Corke)."""

from __future__ import annotations

import numpy as np
import pytest

from app.reference import chain as rc
from app.reference import dh, numeric, rotations, transforms
from app.reference.measures import condition_number

from ..conftest import dh_table

QN = np.array([0, np.pi / 4, np.pi, 0, np.pi / 4, 0])
QR = np.array([0, np.pi / 2, -np.pi / 2, 0, 0, 0])


def chain(name: str) -> rc.Chain:
    t = dh_table(name)
    return dh.chain_from_dh(t["links"], t["convention"])


def test_puma_jacob0_at_qn_seed004() -> None:
    J = rc.geometric_jacobian(chain("puma560"), QN, "tool")
    expected = np.array(
        [
            [0.1501, 0.0144, 0.3197, 0, 0, 0],
            [0.5963, 0, 0, 0, 0, 0],
            [0, 0.5963, 0.2910, 0, 0, 0],
            [0, 0, 0, 0.7071, 0, 1],
            [0, -1, -1, 0, -1, 0],
            [1, 0, 0, -0.7071, 0, 0],
        ]
    )
    np.testing.assert_allclose(J, expected, atol=5e-5)


def test_puma_first_order_difference_seed004() -> None:
    """dT/dq1 ≈ (T(qn + δe₁) − T(qn))/δ, δ = 1e-6: translation column [0.1500, 0.5963, 0], ω = [0, 0, 1]."""
    t = dh_table("puma560")
    J = numeric.first_order_difference_jacobian(lambda q: dh.dh_forward_kinematics(t["links"], q, "standard")["tool"], QN)
    np.testing.assert_allclose(J[:, 0], [0.15005, 0.5963, 0, 0, 0, 1], atol=5e-5)
    np.testing.assert_allclose(J[:3, 1], [0.0144, 0, 0.5963], atol=5e-5)


def test_puma_near_wrist_singularity_seed004() -> None:
    q = QR.copy()
    q[4] = np.radians(5)
    J = rc.geometric_jacobian(chain("puma560"), q, "tool")
    assert np.linalg.det(J) == pytest.approx(-1.5509e-5, rel=1e-4)
    assert condition_number(J) == pytest.approx(235.2498, rel=1e-6)
    qd = np.linalg.solve(J, [0, 0, 0.1, 0, 0, 0])
    np.testing.assert_allclose(qd, [0, -4.9261, 9.8522, 0, -4.9261, 0], atol=5e-5)


def test_puma_wrench_to_torque_seed004() -> None:
    """τ = ⁰Jᵀ·[0, 20, 0, 0, 0, 0] → τ₁ = 11.9261 N·m; and Craig's force propagation agrees."""
    c = chain("puma560")
    J = rc.geometric_jacobian(c, QN, "tool")
    F0 = np.array([0, 20, 0, 0, 0, 0])
    tau = J.T @ F0
    np.testing.assert_allclose(tau, [11.9261, 0, 0, 0, 0, 0], atol=5e-5)
    R = rc.forward_kinematics(c, QN)["tool"][:3, :3]
    tau_prop, _ = rc.static_force_propagation(c, QN, "tool", np.concatenate([R.T @ F0[:3], R.T @ F0[3:]]))
    np.testing.assert_allclose(tau_prop, tau, atol=1e-12)


def test_wrench_transform_seed004() -> None:
    """A frame displaced 2 m along x carrying 3 N along y: 6 N·m about z (tr2jac(transl(2,0,0))ᵀ·F)."""
    T = rotations.trans(2, 0, 0)
    # Corke's tr2jac(T) maps twists from the world to the displaced frame; its transpose maps wrenches back.
    Jv = transforms.velocity_transform(np.linalg.inv(T))
    F = Jv.T @ np.array([0, 3, 0, 0, 0, 0])
    np.testing.assert_allclose(F, [0, 3, 0, 0, 0, 6], atol=1e-12)
    np.testing.assert_allclose(transforms.force_transform(T) @ [0, 3, 0, 0, 0, 0], F, atol=1e-12)


def test_twolink_pseudo_inverse_seed004() -> None:
    c = chain("planar2")
    J = rc.geometric_jacobian(c, np.array([1.0, 1.0]), "tool")
    np.testing.assert_allclose(J[:2], [[-1.7508, -0.9093], [0.1242, -0.4161]], atol=5e-5)
    qd = np.linalg.pinv(J) @ [0.1, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(qd, [-0.0698, 0.0431], atol=5e-5)
    np.testing.assert_allclose((J @ qd)[0], 0.0829, atol=5e-5)
    qd_xy = np.linalg.solve(J[:2], [0.1, 0])
    np.testing.assert_allclose(J @ qd_xy, [0.1, 0, 0, 0, 0, -0.0642], atol=5e-5)


def test_p8_pseudo_inverse_and_null_space_seed004() -> None:
    c = chain("p8")
    q = np.concatenate([[0, 0], QN])
    J = rc.geometric_jacobian(c, q, "tool")
    qd = np.linalg.pinv(J) @ [0.2, 0.2, 0.2, 0, 0, 0]
    np.testing.assert_allclose(qd[1:], [0.1799, 0.0338, -0.3569, 0.0441, 0.0478, 0.3128, -0.0338], atol=5e-5)
    N = np.linalg.svd(J)[2][6:].T
    qp = N @ np.linalg.pinv(N) @ np.array([0, 0, 0, 0, -0.1, 0, 0, 0])
    assert np.linalg.norm(J @ qp) < 1e-12 and np.linalg.norm(qp) > 1e-3


@pytest.mark.parametrize("seed", range(5))
def test_scara_jacobian_formula_seed003(seed: int) -> None:
    """⁰J and ⁴J₄ of the RRRP SCARA (modified DH, l1 = l2 = 0.3) as seed 003 writes them."""
    rng = np.random.default_rng(seed)
    t1, t2, t3 = rng.uniform(-np.pi, np.pi, 3)
    d4 = rng.uniform(0, 0.4)
    l1 = l2 = 0.3
    s1, c1, s12, c12 = np.sin(t1), np.cos(t1), np.sin(t1 + t2), np.cos(t1 + t2)
    J0 = np.array(
        [
            [-l2 * s12 - l1 * s1, -l2 * s12, 0, 0],
            [l2 * c12 + l1 * c1, l2 * c12, 0, 0],
            [0, 0, 0, -1],
            [0, 0, 0, 0],
            [0, 0, 0, 0],
            [1, 1, 1, 0],
        ]
    )
    J4 = np.array(
        [
            [l1 * np.sin(t2 + t3) + l2 * np.sin(t3), l2 * np.sin(t3), 0, 0],
            [-l1 * np.cos(t2 + t3) - l2 * np.cos(t3), -l2 * np.cos(t3), 0, 0],
            [0, 0, 0, 1],
            [0, 0, 0, 0],
            [0, 0, 0, 0],
            [-1, -1, -1, 0],
        ]
    )
    q = np.array([t1, t2, t3, d4])
    c = chain("scara")
    np.testing.assert_allclose(rc.geometric_jacobian(c, q, "tool"), J0, atol=1e-12)
    JN, J0_prop = rc.velocity_propagation_jacobian(c, q, "tool")
    np.testing.assert_allclose(JN, J4, atol=1e-12)
    np.testing.assert_allclose(J0_prop, J0, atol=1e-12)
    T = dh.dh_forward_kinematics(dh_table("scara")["links"], q, "modified")["tool"]
    np.testing.assert_allclose(T[:3, 3], [l2 * c12 + l1 * c1, l2 * s12 + l1 * s1, -d4], atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_rrp_jacobian_formula_seed002(seed: int) -> None:
    """The spherical RRP arm: p = d3·(c1c2, s1c2, s2); ³J = [[0, d3, 0], [−d3c2, 0, 0], [0, 0, 1]]."""
    rng = np.random.default_rng(seed)
    t1, t2 = rng.uniform(-np.pi, np.pi, 2)
    d3 = rng.uniform(0.1, 1.5)
    s1, c1, s2, c2 = np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)
    q = np.array([t1, t2, d3])
    c = chain("rrp")
    T = rc.forward_kinematics(c, q)["tool"]
    np.testing.assert_allclose(T[:3, 3], d3 * np.array([c1 * c2, s1 * c2, s2]), atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], [[-c1 * s2, s1, c1 * c2], [-s1 * s2, -c1, s1 * c2], [c2, 0, s2]], atol=1e-12)
    J3, J0 = rc.velocity_propagation_jacobian(c, q, "tool")
    np.testing.assert_allclose(J3[:3], [[0, d3, 0], [-d3 * c2, 0, 0], [0, 0, 1]], atol=1e-12)
    J0_lin = np.array([[-s1 * c2 * d3, -c1 * s2 * d3, c1 * c2], [c1 * c2 * d3, -s1 * s2 * d3, s1 * c2], [0, c2 * d3, s2]])
    np.testing.assert_allclose(J0[:3], J0_lin, atol=1e-12)
    assert np.linalg.det(J0_lin) == pytest.approx(d3**2 * c2, abs=1e-12)


@pytest.mark.parametrize("name", ["puma560", "stanford", "scara", "rrp", "planar3", "p8"])
def test_dh_product_equals_chain_and_algorithms_agree(name: str) -> None:
    """Textbook A-matrix product = chain FK; z×(p−p), propagation and finite differences agree."""
    t = dh_table(name)
    c = chain(name)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(-1, 1, len(t["links"]))
        direct = dh.dh_forward_kinematics(t["links"], q, t["convention"])
        fk = rc.forward_kinematics(c, q)
        for frame, T in direct.items():
            np.testing.assert_allclose(fk[frame], T, atol=1e-12)
        J = rc.geometric_jacobian(c, q, "tool")
        np.testing.assert_allclose(rc.velocity_propagation_jacobian(c, q, "tool")[1], J, atol=1e-12)
        Jfd = numeric.first_order_difference_jacobian(
            lambda x: dh.dh_forward_kinematics(t["links"], x, t["convention"])["tool"], q, central=True
        )
        np.testing.assert_allclose(Jfd, J, atol=1e-8)
        p = rc.forward_kinematics(c, q)["tool"][:3, 3]
        S = np.eye(6)
        S[:3, 3:] = rotations.skew(p)
        np.testing.assert_allclose(rc.spatial_jacobian(c, q, "tool"), S @ J, atol=1e-12)


def test_force_propagation_equals_jacobian_transpose_on_dh_robots() -> None:
    rng = np.random.default_rng(11)
    for name in ["puma560", "stanford", "scara", "rrp", "p8"]:
        c = chain(name)
        for _ in range(10):
            q = rng.uniform(-1, 1, c.ndof)
            F_N = rng.normal(size=6)
            JN, _ = rc.velocity_propagation_jacobian(c, q, "tool")
            tau, _ = rc.static_force_propagation(c, q, "tool", F_N)
            np.testing.assert_allclose(tau, JN.T @ F_N, atol=1e-12)


def test_velocity_and_force_transforms_are_dual() -> None:
    rng = np.random.default_rng(5)
    for _ in range(10):
        T = rotations.homogeneous(rotations.rot_axis(rng.normal(size=3), rng.uniform(-3, 3)), rng.normal(size=3))
        Tv, Tf = transforms.velocity_transform(T), transforms.force_transform(T)
        np.testing.assert_allclose(Tf, np.linalg.inv(Tv).T, atol=1e-12)
        V, F = rng.normal(size=6), rng.normal(size=6)
        # power is frame-independent: (ᴬF)ᵀ·ᴬV = (ᴮF)ᵀ·ᴮV
        assert (Tf @ F) @ (Tv @ V) == pytest.approx(F @ V, abs=1e-12)


def test_orientation_angle_conventions() -> None:
    """Pins: which product each angle kind means, and where B(φ) maps rates."""
    a = np.array([0.3, 0.4, 1.1])  # ϑ = 0.4 > 0: the principal ZYZ solution
    np.testing.assert_allclose(
        rotations.matrix_from_angles("rpy", a), rotations.rotz(1.1) @ rotations.roty(0.4) @ rotations.rotx(0.3)
    )
    np.testing.assert_allclose(
        rotations.matrix_from_angles("rpy_xyz", a), rotations.rotx(0.3) @ rotations.roty(0.4) @ rotations.rotz(1.1)
    )
    for kind in rotations.ANGLE_KINDS:
        R = rotations.matrix_from_angles(kind, a)
        np.testing.assert_allclose(rotations.angles_from_matrix(kind, R), a, atol=1e-12)
        # ω = B(φ)·φ̇ from S(ω) = Ṙ·Rᵀ by central differences
        rate = np.array([0.2, -0.7, 0.5])
        h = 1e-6
        dR = (rotations.matrix_from_angles(kind, a + h * rate) - rotations.matrix_from_angles(kind, a - h * rate)) / (2 * h)
        np.testing.assert_allclose(numeric.vee(dR @ R.T), rotations.angular_velocity_map(kind, a) @ rate, atol=1e-8)


def test_quaternion_order_is_xyzw() -> None:
    R = rotations.rotz(np.pi / 2)
    np.testing.assert_allclose(rotations.quaternion_from_matrix(R), [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(rotations.matrix_from_quaternion([0, 0, np.sqrt(0.5), np.sqrt(0.5)]), R, atol=1e-12)
