"""/conditioning: the seeds' numbers, known singularities, identities, and ∂w/∂q against finite differences.

The gradient test runs on every built-in, the 48 example-robot-data robots beyond the curated arms included
(quadrupeds' feet, humanoids' hands, tiago's 48 joints: ~12 s more for the file on 2 cores)."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.reference import chain as rc
from app.reference.measures import condition_number, yoshikawa_manipulability

from ..conftest import BUILTINS, builtin, random_q, reference_chain

QR = np.array([0, np.pi / 2, -np.pi / 2, 0, 0, 0])


def cond(client: TestClient, name: str, q: object, code: int = 200, **kw: object) -> dict:
    r = client.post(f"/robots/{name}/conditioning", json={"q": q, **kw})
    assert r.status_code == code, r.text
    return r.json()


def test_puma_near_wrist_singularity_seed004(client: TestClient) -> None:
    q = QR.copy()
    q[4] = np.radians(5)
    body = cond(client, "puma560", q.tolist())
    assert body["determinant"] == pytest.approx(-1.5509e-5, rel=1e-4)
    assert body["condition_number"] == pytest.approx(235.2498, rel=1e-6)
    assert body["manipulability"] == pytest.approx(abs(body["determinant"]), rel=1e-9)
    assert body["inverse_condition"] == pytest.approx(1 / 235.2498, rel=1e-6)
    assert body["rank"] == 6 and not body["is_singular"]


@pytest.mark.parametrize(
    "name,q,rows",
    [
        ("puma560", QR.tolist(), "all"),  # q5 = 0: wrist singularity
        ("planar2", [0.7, 0.0], "translation"),  # stretched out
        ("planar3", [0.3, 0.0, 0.0], ["vx", "vy", "wz"]),  # stretched out, planar rows
        ("scara", [0.4, 0.0, 0.3, 0.1], ["vx", "vy", "vz"]),  # θ2 = 0
        ("rrp", [0.3, np.pi / 2, 0.5], "translation"),  # cos θ2 = 0
        ("rrp", [0.3, 0.4, 0.0], "translation"),  # d3 = 0
    ],
)
def test_known_singularities_are_flagged(client: TestClient, name: str, q: list, rows: object) -> None:
    body = cond(client, name, q, rows=rows)
    assert body["condition_number"] is None and body["is_singular"] and body["inverse_condition"] == 0.0
    assert body["rank"] < len(body["singular_values"])
    assert body["manipulability"] < 1e-12


def test_regular_configurations_are_not_singular(client: TestClient) -> None:
    for name, q, rows, square in (
        ("planar2", [0.7, 1.0], "translation", False),
        ("scara", [0.4, 1.0, 0.3, 0.1], ["vx", "vy", "vz"], False),
        ("rrp", [0.3, 0.4, 0.5], "translation", True),
    ):
        body = cond(client, name, q, rows=rows)
        assert body["condition_number"] is not None and not body["is_singular"]
        assert (body["determinant"] is not None) == square
    det = cond(client, "rrp", [0.3, 0.4, 0.5], rows="translation")["determinant"]
    assert det == pytest.approx(0.5**2 * np.cos(0.4), rel=1e-9)  # seed 002: det ⁰J = d3²·c2


def test_square_jacobian_identities_and_ellipsoid(client: TestClient) -> None:
    chain = reference_chain("ur5")
    robot = builtin("ur5")
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = random_q(robot, rng)
        J = rc.geometric_jacobian(chain, q, "tool0")
        body = cond(client, "ur5", q.tolist())
        s = np.linalg.svd(J, compute_uv=False)
        np.testing.assert_allclose(body["singular_values"], s, atol=1e-9)
        assert body["manipulability"] == pytest.approx(abs(np.linalg.det(J)), rel=1e-8)
        assert body["determinant"] == pytest.approx(np.linalg.det(J), rel=1e-8)
        assert body["manipulability"] == pytest.approx(yoshikawa_manipulability(J), rel=1e-8)
        assert body["condition_number"] == pytest.approx(condition_number(J), rel=1e-8)
        axes = np.array(body["ellipsoid"]["axes"])
        radii = np.array(body["ellipsoid"]["radii"])
        # each axis u with radius σ satisfies J·Jᵀ·u = σ²·u, and the axes are orthonormal
        np.testing.assert_allclose((J @ J.T @ axes.T).T, axes * radii[:, None] ** 2, atol=1e-8)
        np.testing.assert_allclose(axes @ axes.T, np.eye(6), atol=1e-10)


def test_rows_select_translation_or_rotation(client: TestClient) -> None:
    chain = reference_chain("panda")
    q = random_q(builtin("panda"), np.random.default_rng(1))
    J = rc.geometric_jacobian(chain, q, "panda_link8")
    for rows, sl in (("translation", slice(0, 3)), ("rotation", slice(3, 6))):
        body = cond(client, "panda", q.tolist(), rows=rows)
        np.testing.assert_allclose(body["singular_values"], np.linalg.svd(J[sl], compute_uv=False), atol=1e-9)
        assert body["manipulability"] == pytest.approx(yoshikawa_manipulability(J[sl]), rel=1e-8)
        assert body["determinant"] is None and body["rows"] == (
            ["vx", "vy", "vz"] if rows == "translation" else ["wx", "wy", "wz"]
        )


@pytest.mark.parametrize("name", BUILTINS)
def test_manipulability_gradient_matches_central_differences(client: TestClient, name: str) -> None:
    robot, chain = builtin(name), reference_chain(name)
    rng = np.random.default_rng(17)
    rows = "translation" if robot.dof < 6 else "all"
    sl = slice(0, 3) if rows == "translation" else slice(0, 6)
    for _ in range(3):
        q = random_q(robot, rng)
        body = cond(client, name, q.tolist(), rows=rows)
        h = 1e-6

        def w(x: np.ndarray) -> float:  # Π σᵢ = √det(J·Jᵀ) without the round-off of a determinant near zero
            J = rc.geometric_jacobian(chain, x, robot.tip_frame)[sl]
            return float(np.prod(np.linalg.svd(J, compute_uv=False))) if J.shape[0] <= J.shape[1] else 0.0

        numeric = np.array([(w(q + h * e) - w(q - h * e)) / (2 * h) for e in np.eye(robot.dof)])
        assert body["manipulability"] == pytest.approx(w(q), rel=1e-8, abs=1e-12)
        np.testing.assert_allclose(body["manipulability_gradient"], numeric, atol=1e-6 * max(1.0, np.abs(numeric).max()))


def test_manipulability_of_more_rows_than_joints_is_zero(client: TestClient) -> None:
    """planar2 with all six rows: J·Jᵀ (6×6, rank 2) is singular, so √det(J·Jᵀ) = 0, yet J has full column rank."""
    body = cond(client, "planar2", [0.3, 1.0])
    assert body["manipulability"] == 0.0 and body["manipulability_gradient"] == [0.0, 0.0]
    assert body["rank"] == 2 and body["condition_number"] is not None and body["determinant"] is None
    xy = cond(client, "planar2", [0.3, 1.0], rows=["vx", "vy"])
    assert xy["manipulability"] == pytest.approx(abs(np.sin(1.0)), rel=1e-9)  # |det| of the 2×2 planar J: l1·l2·|sin θ2|


def test_gradient_points_away_from_the_singularity(client: TestClient) -> None:
    """Stepping along ∂w/∂q raises w: null-space motion away from singularities works with it."""
    q = QR.copy()
    q[4] = np.radians(5)
    body = cond(client, "puma560", q.tolist())
    g = np.array(body["manipulability_gradient"])
    after = cond(client, "puma560", (q + 1e-3 * g / np.linalg.norm(g)).tolist())
    assert after["manipulability"] > body["manipulability"]


def test_batch_scans_a_trajectory(client: TestClient) -> None:
    q5 = np.linspace(-0.2, 0.2, 41)
    qs = [[0, np.pi / 2, -np.pi / 2, 0, a, 0] for a in q5]
    r = client.post("/robots/puma560/conditioning", json={"qs": qs, "gradient": False})
    assert r.status_code == 200
    body = r.json()
    assert len(body["singular_values"]) == 41 and body["manipulability_gradient"] == [None] * 41
    flags = body["is_singular"]
    assert flags[20] and body["condition_number"][20] is None and sum(flags) == 1


def test_tolerance_and_threshold_are_settable(client: TestClient) -> None:
    q = QR.copy()
    q[4] = np.radians(5)
    assert cond(client, "puma560", q.tolist(), singular_threshold=0.01)["is_singular"]
    loose = cond(client, "puma560", q.tolist(), tolerance=0.01)
    assert loose["rank"] == 5 and loose["condition_number"] is None
    cond(client, "puma560", q.tolist(), code=422, rows=[])
    cond(client, "puma560", q.tolist(), code=422, rows=["vq"])
    cond(client, "puma560", q.tolist(), code=422, tolerance=-1)
