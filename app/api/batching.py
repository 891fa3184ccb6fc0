"""Request → arrays: configurations and per-configuration vectors, with messages that name the field."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InvalidInput, TooLarge
from ..kinematics.robot import Robot
from .schemas import Configurations


def configurations(robot: Robot, body: Configurations, max_batch: int) -> tuple[np.ndarray, bool]:
    """(Q of shape (B, dof), batched) from `q` or `qs`."""
    if isinstance(body.q, np.ndarray):  # an application/x-npy body
        return _checked_array(robot, body.q[None, :], "q (the .npy body)"), False
    if body.q is not None:
        return robot.joint_values(body.q, "q")[None, :], False
    qs = body.qs if body.qs is not None else []  # a list, or the array of an application/x-npy body
    if len(qs) > max_batch:
        raise TooLarge(f"qs has {len(qs)} configurations; the limit (KINSERVE_MAX_BATCH) is {max_batch}")
    if len(qs) == 0:
        raise InvalidInput("qs is empty; give at least one configuration")
    if isinstance(qs, np.ndarray):
        return _checked_array(robot, qs, "qs (the .npy body)"), True
    try:  # the common case, lists of the right length, in one pass
        Q = np.asarray(qs, dtype=float)
    except (TypeError, ValueError):  # ragged, or {name: value} objects
        Q = None
    if Q is not None and Q.shape == (len(qs), robot.dof):
        return Q, True
    return np.stack([robot.joint_values(v, f"qs[{i}]") for i, v in enumerate(qs)]), True


def _checked_array(robot: Robot, Q: np.ndarray, field: str) -> np.ndarray:
    """Q (B, dof) as given in a binary body: one value per joint, all finite."""
    if Q.shape[1] != robot.dof:
        raise InvalidInput(robot.count_message(f"{field} row", Q.shape[1]))
    bad = np.argwhere(~np.isfinite(Q))
    if bad.size:
        raise InvalidInput(f"{field} holds a non-finite value at {tuple(int(i) for i in bad[0])}")
    return Q


def optional_per_configuration(
    single: Sequence[float] | None, many: Sequence[Sequence[float]] | None, count: int, size: int, name: str, what: str
) -> np.ndarray | None:
    """Like :func:`per_configuration`, but None when neither is given."""
    if single is None and many is None:
        return None
    return per_configuration(single, many, count, size, name, what)


def per_configuration(
    single: Sequence[float] | None, many: Sequence[Sequence[float]] | None, count: int, size: int, name: str, what: str
) -> np.ndarray:
    """(B, size) array from one vector applied to every configuration, or one vector per configuration."""
    plural = f"{name}s"
    if single is not None and many is not None:
        raise InvalidInput(f"give {name} or {plural}, not both")
    if single is None and many is None:
        raise InvalidInput(f"{name} is required: {what}")
    if many is not None:
        if len(many) != count:
            raise InvalidInput(f"{plural} has {len(many)} entries; there are {count} configurations")
        for i, row in enumerate(many):
            if len(row) != size:
                raise InvalidInput(f"{plural}[{i}] has {len(row)} values; expected {size} ({what})")
        return np.asarray(many, dtype=float).reshape(count, size)
    assert single is not None
    if len(single) != size:
        raise InvalidInput(f"{name} has {len(single)} values; expected {size} ({what})")
    return np.tile(np.asarray(single, dtype=float), (count, 1))
