"""The in-process peers of the service benchmark: raw Pinocchio from a Python loop, and the Robotics Toolbox.

µs per call (per configuration for the Pinocchio loops, UR5, batch 1000, joint values uniform in ±3 rad;
the toolbox on its DH PUMA 560 at ``qn``), the best of five repetitions as ``timeit`` takes it: noise only
ever slows a run down. The toolbox is optional: installed with ``pip install -e '.[bench]'``, or a folder
holding it named by ``KINSERVE_RTB_PATH`` (appended to ``sys.path``, so the service's own numpy is used);
without it its figures are None.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from app.registry.registry import Registry


def per_call_us(fn: Callable[[], Any], n: int) -> float:
    """µs per call of ``fn``: the best of five runs of ``n`` calls."""
    fn()
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best * 1e6


def raw_pinocchio_us(quick: bool) -> dict[str, float | None]:
    """Pinocchio called from a Python loop over 1000 UR5 configurations, µs per configuration: the world
    Jacobian of tool0 (``computeFrameJacobian``), ``rnea`` (q, q̇, q̈), ``rneaInParallel`` (one thread, the
    whole batch in one call) and ``crba``."""
    robot = Registry(Path(tempfile.mkdtemp())).builtin("ur5")
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id("tool0")
    rng = np.random.default_rng(0)
    Q = robot.configurations(rng.uniform(-3, 3, (1000, robot.dof)))
    V, A = rng.uniform(-1, 1, (2, 1000, robot.dof))
    pool = pin.ModelPool(model, 1)
    Qt, Vt, At = Q.T.copy(), V.T.copy(), A.T.copy()

    def jacobian() -> None:
        for q in Q:
            pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)

    def rnea() -> None:
        for q, v, a in zip(Q, V, A, strict=True):
            pin.rnea(model, data, q, v, a)

    def crba() -> None:
        for q in Q:
            pin.crba(model, data, q)

    reps = 3 if quick else 10
    return {
        "raw_pinocchio_jacobian_us": per_call_us(jacobian, reps) / len(Q),
        "raw_pinocchio_rnea_us": per_call_us(rnea, reps) / len(Q),
        "raw_pinocchio_rnea_parallel_us": per_call_us(lambda: pin.rneaInParallel(1, pool, Qt, Vt, At), reps) / len(Q),
        "raw_pinocchio_crba_us": per_call_us(crba, reps) / len(Q),
    }


def toolbox() -> ModuleType | None:
    """``roboticstoolbox``, or None when it is not installed (nor in ``KINSERVE_RTB_PATH``)."""
    path = os.environ.get("KINSERVE_RTB_PATH")
    if path and path not in sys.path:
        sys.path.append(path)
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None
    return rtb


def toolbox_us(quick: bool) -> dict[str, float | None]:
    """The toolbox's DH PUMA 560 at ``qn``, µs per call: ``jacob0`` (DH and ETS), ``rne`` (q̇ = q̈ = 0.1 rad/s,
    rad/s² on every joint) and ``inertia``."""
    rtb = toolbox()
    if rtb is None:
        return dict.fromkeys(("rtb_dh_jacob0_us", "rtb_ets_jacob0_us", "rtb_puma_rne_us", "rtb_puma_inertia_us"))
    puma = rtb.models.DH.Puma560()
    ets = puma.ets()
    q, rate = puma.qn, np.full(6, 0.1)
    return {
        "rtb_dh_jacob0_us": per_call_us(lambda: puma.jacob0(q), 20 if quick else 100),
        "rtb_ets_jacob0_us": per_call_us(lambda: ets.jacob0(q), 500 if quick else 3000),
        "rtb_puma_rne_us": per_call_us(lambda: puma.rne(q, rate, rate), 20 if quick else 200),
        "rtb_puma_inertia_us": per_call_us(lambda: puma.inertia(q), 20 if quick else 200),
    }


def in_process_us(quick: bool) -> dict[str, float | None]:
    return {**raw_pinocchio_us(quick), **toolbox_us(quick)}
