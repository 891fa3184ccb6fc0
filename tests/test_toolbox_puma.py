"""The PUMA 560 built-in against Corke's Robotics Toolbox (rigid-body terms only: Jm = B = Tc = 0).

The toolbox is not a dependency. Point ``KINSERVE_RTB_PATH`` at a folder holding it (e.g. one made by
``pip install --target DIR roboticstoolbox-python``); it is appended to ``sys.path``, after the virtualenv, so
the service's own numpy is used. Without it the comparison is skipped; the published gravity load is not.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from app.kinematics import queries

from .conftest import builtin

QN = np.array([0, np.pi / 4, -np.pi, 0, np.pi / 4, 0])  # the toolbox's qn (Puma560.py)


def test_gravity_load_at_qn_is_the_published_one() -> None:
    """Corke, Robotics, Vision and Control (2011), §9.2.2: ``p560.gravload(qn)`` prints
    [-0.0000, 31.6399, 6.0351, 0.0000, 0.0283, 0] N·m (motor inertia does not enter gravity)."""
    robot = builtin("puma560")
    g = queries.gravity_torques(robot, robot.configurations(QN[None]), None, None)[0]
    np.testing.assert_allclose(g, [0, 31.6399, 6.0351, 0, 0.0283, 0], atol=6e-5)


@pytest.fixture(scope="module")
def puma():  # type: ignore[no-untyped-def]
    path = os.environ.get("KINSERVE_RTB_PATH")
    if path and path not in sys.path:
        sys.path.append(path)
    rtb = pytest.importorskip("roboticstoolbox")
    p = rtb.models.DH.Puma560()
    for link in p.links:  # rigid-body dynamics only, as the service
        link.Jm, link.B, link.Tc = 0.0, 0.0, [0.0, 0.0]
    return p


def test_rne_inertia_gravload_match_the_toolbox(puma) -> None:  # type: ignore[no-untyped-def]
    robot = builtin("puma560")
    rng = np.random.default_rng(560)
    Q = np.vstack([np.zeros(6), QN, rng.uniform(-np.pi, np.pi, (8, 6))])
    V, A = rng.uniform(-2, 2, Q.shape), rng.uniform(-3, 3, Q.shape)
    tau = queries.inverse_dynamics(robot, Q, V, A)
    M = queries.mass_matrices(robot, Q)
    terms = queries.dynamics_terms(robot, Q, V)
    for b, q in enumerate(Q):
        scale = max(1.0, float(np.abs(tau[b]).max()))
        np.testing.assert_allclose(tau[b], puma.rne(q, V[b], A[b]), atol=1e-9 * scale, err_msg=f"rne at {b}")
        np.testing.assert_allclose(
            M[b], puma.inertia(q), atol=1e-9 * max(1.0, float(np.abs(M[b]).max())), err_msg=f"inertia at {b}"
        )
        np.testing.assert_allclose(terms.g[b], puma.gravload(q), atol=1e-9 * 40, err_msg=f"gravload at {b}")
        np.testing.assert_allclose(
            terms.C[b] @ V[b], puma.coriolis(q, V[b]) @ V[b], atol=1e-9 * scale, err_msg=f"coriolis at {b}"
        )
