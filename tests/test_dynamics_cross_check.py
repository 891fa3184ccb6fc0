"""Pinocchio-backed dynamics against the textbook reference (:mod:`app.reference.dynamics`) on every built-in robot
with inertial data: τ (RNEA), M, C, g and q̈ at seeded random (q, q̇, q̈), with and without a payload and with
another gravity vector; and the reference's C against Christoffel symbols of its own M by finite differences.
Tolerance 1e-9 relative to the size of each answer.

Every built-in with inertial data is checked. On the DH tables and the 16 curated arms all 20 configurations of
the main test are compared with the reference; on the other example-robot-data robots (:data:`ERD_EXTRA`: trees
of up to 48 joints, where the reference's Python RNEA, M and C cost ~0.3 s per configuration) Pinocchio still
computes all 20 (the batched path) and the first :data:`N_REFERENCE_EXTRA` are compared, which keeps this file
at about a minute instead of two and a half."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from app.errors import ConfigurationError
from app.kinematics import queries
from app.reference import dynamics as rd

from .conftest import BUILTINS, ERD_EXTRA, builtin, random_q, reference_chain

N_CONFIGS = 20  # ≥ queries.PARALLEL_MIN_BATCH: the batched RNEA path runs too
N_REFERENCE_EXTRA = 4  # of them compared with the reference on ERD_EXTRA robots
# Robots whose mass matrix is singular: a movable joint carries no mass (romeo's hands), so q̈ is undefined and
# forward dynamics answers a 422 naming those joints instead.
SINGULAR_M = {"romeo": ("LHand", "RHand", "LThumb1", "RThumb3")}
TOL = 1e-9
G = np.array([0.0, 0.0, -9.81])
DYNAMIC = [n for n in BUILTINS if builtin(n).has_inertia and not builtin(n).indefinite_inertias]
PAYLOAD_COM = np.array([0.02, -0.01, 0.05])
PAYLOAD_I = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.002], [0.0, 0.002, 0.015]])


def close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=TOL * scale, err_msg=what)


def motions(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    robot = builtin(name)
    rng = np.random.default_rng(zlib.crc32(f"dyn-{name}".encode()))
    Q = np.array([random_q(robot, rng) for _ in range(N_CONFIGS)])
    return Q, rng.uniform(-1.5, 1.5, Q.shape), rng.uniform(-3, 3, Q.shape)


def test_every_builtin_arm_has_inertia() -> None:
    assert {"puma560", "stanford", "ur5", "panda", "kinova"} <= set(DYNAMIC)


def test_a_builtin_with_an_indefinite_inertia_refuses_dynamics_naming_the_link() -> None:
    """romeo_laas_small's left hip pitch body has a principal moment of −0.0027 kg·m² (its URDF's numbers):
    an indefinite mass matrix, so the dynamics routes answer 422 naming it; its kinematics still answer."""
    from app.errors import InvalidInput

    robot = builtin("romeo_laas_small")
    assert len(robot.indefinite_inertias) == 2 and "LHipPitch_link" in robot.indefinite_inertias[0]
    Q = np.zeros((1, robot.dof))
    with pytest.raises(InvalidInput) as refused:
        queries.inverse_dynamics(robot, Q, Q, Q)
    assert "LHipPitch_link" in refused.value.message and "not positive semi-definite" in refused.value.message
    assert queries.frame_poses(robot, Q, [robot.frame_id(robot.tip_frame)]).shape == (1, 1, 4, 4)


@pytest.mark.parametrize("name", DYNAMIC)
def test_dynamics_match_reference(name: str) -> None:
    robot, chain = builtin(name), reference_chain(name)
    Q, V, A = motions(name)
    tau = queries.inverse_dynamics(robot, Q, V, A)
    tau_loop = queries.inverse_dynamics(robot, Q[:3], V[:3], A[:3])  # below the batched path's threshold
    M = queries.mass_matrices(robot, Q)
    terms = queries.dynamics_terms(robot, Q, V)
    close(tau_loop, tau[:3], f"{name}: batched RNEA vs loop")
    for b in range(N_REFERENCE_EXTRA if name in ERD_EXTRA else N_CONFIGS):
        q, v, a = Q[b], V[b], A[b]
        M_ref = rd.mass_matrix(chain, q)
        g_ref = rd.newton_euler(chain, q, 0 * v, 0 * a, G)
        close(tau[b], rd.newton_euler(chain, q, v, a, G), f"{name} τ at {b}")
        close(M[b], M_ref, f"{name} M at {b}")
        close(terms.M[b], M_ref, f"{name} terms M at {b}")
        close(terms.C[b], rd.coriolis_matrix(chain, q, v), f"{name} C at {b}")
        close(terms.g[b], g_ref, f"{name} g at {b}")
        close(terms.g[b], rd.gravity_torques(chain, q, G), f"{name} g = −ΣJᵥᵀmg at {b}")
        close(terms.nle[b], rd.newton_euler(chain, q, v, 0 * a, G), f"{name} nle at {b}")
        close(
            M_ref @ a + rd.coriolis_matrix(chain, q, v) @ v + g_ref,
            rd.newton_euler(chain, q, v, a, G),
            "reference: M·q̈ + C·q̇ + g = RNEA",
        )


@pytest.mark.parametrize("name", DYNAMIC)
def test_payload_and_gravity_vector_match_reference(name: str) -> None:
    robot, chain = builtin(name), reference_chain(name)
    Q, V, A = motions(name)
    Q, V, A = Q[:6], V[:6], A[:6]
    gravity = np.array([1.5, -2.0, -7.0])
    frame = robot.tip_frame
    payload = queries.PayloadIn(robot.frame_id(frame), 2.5, PAYLOAD_COM, PAYLOAD_I)
    loaded = rd.with_payload(chain, frame, 2.5, PAYLOAD_COM, PAYLOAD_I)
    tau = queries.inverse_dynamics(robot, Q, V, A, gravity, payload)
    M = queries.mass_matrices(robot, Q, payload)
    terms = queries.dynamics_terms(robot, Q, V, gravity, payload)
    if name in SINGULAR_M:
        with pytest.raises(ConfigurationError, match="mass matrix .* is singular") as refused:
            queries.forward_dynamics(robot, Q, V, tau, gravity, payload)
        assert all(joint in refused.value.message for joint in SINGULAR_M[name])
        assert min(np.linalg.svd(rd.mass_matrix(chain, Q[0]), compute_uv=False)) < 1e-12  # the reference's M too
    else:
        qdd = queries.forward_dynamics(robot, Q, V, tau, gravity, payload)
        qdd_plain = queries.forward_dynamics(robot, Q, V, queries.inverse_dynamics(robot, Q, V, A, gravity), gravity)
    for b in range(len(Q)):
        q, v, a = Q[b], V[b], A[b]
        close(tau[b], rd.newton_euler(loaded, q, v, a, gravity), f"{name} τ with payload at {b}")
        close(M[b], rd.mass_matrix(loaded, q), f"{name} M with payload at {b}")
        close(terms.C[b], rd.coriolis_matrix(loaded, q, v), f"{name} C with payload at {b}")
        close(terms.g[b], rd.gravity_torques(loaded, q, gravity), f"{name} g with payload at {b}")
    if name not in SINGULAR_M:
        np.testing.assert_allclose(qdd, A, atol=1e-7, err_msg=f"{name}: forward ∘ inverse with payload")
        np.testing.assert_allclose(qdd_plain, A, atol=1e-7, err_msg=f"{name}: forward ∘ inverse")


@pytest.mark.parametrize("name", ["puma560", "stanford", "ur5", "panda"])
def test_reference_coriolis_is_made_of_christoffel_symbols(name: str) -> None:
    """C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)·q̇_k, ∂M by central differences of the reference M."""
    robot, chain = builtin(name), reference_chain(name)
    rng = np.random.default_rng(3)
    q, v = random_q(robot, rng), rng.uniform(-1, 1, robot.dof)
    h, n = 1e-6, robot.dof
    dM = np.array(
        [(rd.mass_matrix(chain, q + h * e) - rd.mass_matrix(chain, q - h * e)) / (2 * h) for e in np.eye(n)]
    )  # dM[k] = ∂M/∂q_k
    gamma = 0.5 * (np.transpose(dM, (1, 2, 0)) + np.transpose(dM, (1, 0, 2)) - dM)  # Γ[i, j, k]
    np.testing.assert_allclose(rd.coriolis_matrix(chain, q, v), gamma @ v, atol=1e-6)
