"""The client is typed for its users: mypy --strict accepts a script that uses it as the docs do, and rejects
one that misuses its answers; and the answer types (kinserve/answers.py) hold the keys the service answers."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any, is_typeddict

import numpy as np
import pytest
from pydantic import BaseModel

from app.api.requests import schemas
from kinserve import answers

ROOT = Path(__file__).resolve().parents[2]

USER_SCRIPT = '''
import asyncio

import numpy as np

from kinserve import AsyncClient, Client, IKSolution, Obstacle
from kinserve.answers import Array


def tip_height(T: Array) -> float:
    return float(T[2, 3])


with Client("http://127.0.0.1:8000") as client:
    ur5 = client.robot("ur5")
    q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
    T = ur5.fkine(q)
    poses = ur5.fkine(np.zeros((4, 6)), ["tool0", "wrist_1_link"])
    J = ur5.jacob0(q, end="tool0") @ np.ones(6)
    w: float = ur5.manipulability(q)
    ws = ur5.manipulability([q, q]).mean()
    sol: IKSolution = ur5.ikine_LM(T, q0=q, tol=1e-10, mask=[1, 1, 1, 0, 0, 0])
    path = [s.q for s in ur5.ikine_LM([T, T])]
    answer = ur5.ik({"translation": [0.4, 0.1, 0.4], "rpy": [3.14, 0.0, 0.0]}, tolerance={"position": 1e-4})
    reached: float = answer["pose"]["quaternion"][3] + answer["position_error"]
    either = ur5.ik(T)  # a 4×4 array: one target or several, as its shape says at run time
    if either["form"] == "single":
        steps: int = either["iterations"]
    table: list[Obstacle] = [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": np.eye(4)}]
    hit: bool = ur5.in_collision(q, table)
    closest = ur5.collisions(q, table, distance=True).get("closest")
    gap = None if closest is None else closest["points"][1] - closest["points"][0]
    rank: int = ur5.conditioning(q, rows="translation")["rank"]
    g = ur5.gravload(q, gravity_vector=[0.0, 0.0, -9.81]) + ur5.rne(q, qdot=[0.1] * 6)
    M = ur5.dynamics_terms(q)["mass_matrix"]
    lower = ur5.summary["joints"][0]["lower"]
    puma = client.load_builtin("puma560")
    height = tip_height(puma.fkine([0.0] * 6))
    with ur5.stream() as stream:
        w = stream.manipulability(q)


async def main() -> None:
    async with AsyncClient() as c:
        J = await c.robot("ur5").jacobe([0.0] * 6)
        robot = await c.load_builtin("ur5")
        w: float = await robot.manipulability([0.0] * 6)
        print(J.shape, w)


asyncio.run(main())
'''

# Each line is a misuse; the comment names the error mypy must report on it.
WRONG_SCRIPT = '''
from kinserve import Client

with Client() as client:
    ur5 = client.robot("ur5")
    q = [0.0] * 6
    ur5.jacob0(q).upper()  # attr-defined: a Jacobian is an array, not a str
    name: str = ur5.fkine(q)  # assignment: a pose is an array
    ur5.jacobian(q, reference="sideways")  # arg-type: world, local or spatial
    ur5.ikine_LM(ur5.fkine(q)).q.upper()  # attr-defined: IKSolution.q is an array
    ur5.manipulability([q, q]).upper()  # attr-defined: a batch's manipulability is an array
    flag: bool = ur5.in_collision([q, q])  # assignment: a batch answers an array of flags
    ur5.ik(ur5.fkine(q), tolerance=1e-6)  # call-overload: tolerance is {"position", "orientation"}
    ur5.conditioning(q)["condition"]  # misc: not a key of the answer
    ur5.collisions(q, obstacles=[{"shape": "cube"}])  # typeddict-item: box, sphere, cylinder, capsule or halfspace
    client.robot("ur5").summary["dof"].upper()  # attr-defined: dof is an int
'''


def mypy(tmp_path: Path, *scripts: tuple[str, str]) -> str:
    """mypy --strict on the scripts, with ``kinserve`` from this tree; the client's own modules are checked by
    `mypy --strict kinserve` (.ci/run), so here they are followed silently (their types are used, not reported)."""
    for name, text in scripts:
        (tmp_path / name).write_text(textwrap.dedent(text))
    env = {**os.environ, "MYPYPATH": str(ROOT)}
    command = [sys.executable, "-m", "mypy", "--strict", "--follow-imports=silent", "--no-error-summary", "--cache-dir", str(tmp_path / "cache")]
    done = subprocess.run([*command, *(name for name, _ in scripts)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert "error: " in done.stdout or done.returncode == 0, done.stdout + done.stderr  # errors found, or none
    return done.stdout


@pytest.mark.slow
def test_a_script_using_the_client_type_checks_and_misuses_are_rejected(tmp_path: Path) -> None:
    out = mypy(tmp_path, ("user.py", USER_SCRIPT), ("wrong.py", WRONG_SCRIPT))
    assert not [line for line in out.splitlines() if line.startswith("user.py")], out
    reported = {int(m.group(1)): m.group(2) for m in re.finditer(r"^wrong\.py:(\d+): error: .*\[([\w-]+)\]$", out, re.M)}
    lines = textwrap.dedent(WRONG_SCRIPT).splitlines()
    expected = {k + 1: line.split("# ")[1].split(":")[0] for k, line in enumerate(lines) if "# " in line}
    assert reported == expected, out


# ---------------------------------------------------------------------------------------------- answers ↔ the service's models
PAIRS: list[tuple[Any, type[BaseModel]]] = [
    (answers.Pose, schemas.PoseOut),
    (answers.Joint, schemas.JointOut),
    (answers.MimicJoint, schemas.MimicJointOut),
    (answers.CollisionModel, schemas.CollisionSummary),
    (answers.RobotSummary, schemas.RobotSummary),
    (answers.CatalogEntry, schemas.CatalogEntryOut),
    (answers.Health, schemas.Health),
    (answers.Ellipsoid, schemas.Ellipsoid),
    (answers.Conditioning, schemas.ConditioningAnswer),
    (answers.ConditioningBatch, schemas.batch_of(schemas.ConditioningAnswer)),
    (answers.Pair, schemas.PairOut),
    (answers.Closest, schemas.ClosestOut),
    (answers.Collisions, schemas.CollisionsAnswer),
    (answers.CollisionsBatch, schemas.batch_of(schemas.CollisionsAnswer)),
    (answers.IKAnswer, schemas.IKAnswer),
    (answers.IKBatch, schemas.batch_of(schemas.IKAnswer)),
    (answers.DynamicsTerms, schemas.DynamicsTermsAnswer),
]


@pytest.mark.parametrize(("typed", "model"), PAIRS, ids=lambda p: getattr(p, "__name__", ""))
def test_each_answer_type_names_the_keys_of_the_services_answer(typed: Any, model: type[BaseModel]) -> None:
    """Same keys; a key the type says may be missing is one the service may leave out (not required)."""
    assert is_typeddict(typed)
    fields = {(info.alias or name): info for name, info in model.model_fields.items()}
    assert typed.__required_keys__ | typed.__optional_keys__ == set(fields), f"{typed.__name__} ≠ {model.__name__}"
    assert not [k for k in typed.__optional_keys__ if fields[k].is_required()]


def test_answers_are_read_as_their_types_say() -> None:
    """Arrays where a type has arrays (null → NaN in a float array), numbers and flags as Python's, keys the type
    does not name kept as they came."""
    batch = answers.read(
        answers.ConditioningBatch,
        {
            "form": "batch",
            "rank": [3, 2],
            "condition_number": [2.5, None],
            "is_singular": [False, True],
            "determinant": None,
            "ellipsoid": [{"radii": [1, 2], "axes": [[1, 0], [0, 1]]}] * 2,
            "extra": [1, 2],
        },
    )
    assert batch["rank"].dtype == np.int64 and batch["is_singular"].dtype == np.bool_
    np.testing.assert_array_equal(batch["condition_number"], [2.5, np.nan])
    assert batch["determinant"] is None and batch["ellipsoid"][1]["axes"].shape == (2, 2)
    assert batch["extra"] == [1, 2]  # type: ignore[typeddict-item]
    single = answers.read_answer(answers.IKAnswer, answers.IKBatch, {"form": "single", "success": True, "iterations": 4, "reason": None})
    assert single["success"] is True and single["iterations"] == 4 and single["reason"] is None
