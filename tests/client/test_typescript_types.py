"""TypeScript types generated from the served OpenAPI document (``openapi-typescript``) accept the service's real
requests and answers under ``tsc --strict``, and ``form`` narrows each compute answer to its single or batch form.

The generator runs on the document the service serves. For every compute route, each body of
:mod:`.answers` (single and batch, and the variants that fill the optional fields; the ones
``test_generated_client`` parses) and its answer become constants typed as that route's request body and 200
answer, ``paths["/robots/{robot_id}/<op>"]["post"]["responses"]["200"]["content"]["application/json"]``. An
object literal must match its type exactly (no field missing, none unknown, each of its declared type), so a
field the schema types wrongly, a null it does not admit or a field it does not declare fails the compile.
Beside that file, files that must not compile: a field of the wrong type, an unknown field of an answer and of
a request, a batch answer labelled single, and for every route the batch form's main field read without
narrowing on ``form``.

The tools (pinned in ``tests/client/typescript/package.json`` and its lock file) are installed once with
``npm ci`` into ``~/.cache/kinserve-ts/<hash of the pins>/``, outside the repository. Skipped where ``node`` or
``npm`` is missing or the install fails, unless ``KINSERVE_REQUIRE_NODE=1`` (CI), which fails instead.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.main import create_app

from .answers import COMPUTE_OPS, answers, is_batch, route, write_document

PINS = Path(__file__).resolve().parent / "typescript"  # package.json and package-lock.json
CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "kinserve-ts"
# Without it openapi-typescript 7 makes every field with a default required (its `defaultNonNullable`, on by
# default): a request body would have to spell out every option. The answers' schemas have no defaults; their
# types are the same either way.
GENERATOR_FLAGS = ["--default-non-nullable", "false"]
TSC_FLAGS = ["--noEmit", "--strict", "--pretty", "false", "--target", "es2022", "--module", "esnext", "--moduleResolution", "bundler"]

# op → the field that tells the forms apart, its TypeScript type in the batch form and in the single form:
# after `if (a.form === "batch")` the field reads as the first, otherwise as the second; unnarrowed, as neither.
NARROWED = {
    "fk": ("poses", "Record<string, Pose>[]", "Record<string, Pose>"),
    "jacobian": ("jacobian", "number[][][]", "number[][]"),
    "velocity": ("twist", "number[][]", "number[]"),
    "inverse-velocity": ("qdot", "number[][]", "number[]"),
    "torques": ("tau", "number[][]", "number[]"),
    "conditioning": ("manipulability", "number[]", "number"),
    "ik": ("q", "number[][]", "number[]"),
    "inverse-dynamics": ("tau", "number[][]", "number[]"),
    "mass-matrix": ("mass_matrix", "number[][][]", "number[][]"),
    "dynamics-terms": ("coriolis_matrix", "number[][][]", "number[][]"),
    "forward-dynamics": ("qddot", "number[][]", "number[]"),
    "collisions": ("in_collision", "boolean[]", "boolean"),
}


def _need(ok: object, why: str) -> None:
    if ok:
        return
    if os.environ.get("KINSERVE_REQUIRE_NODE") == "1":
        pytest.fail(f"TypeScript test prerequisite missing: {why}")
    pytest.skip(why)


@pytest.fixture(scope="module")
def tools() -> Path:
    """The folder of the pinned tools' executables (``openapi-typescript``, ``tsc``), installed on first use."""
    node, npm = shutil.which("node"), shutil.which("npm")
    _need(node and npm, "node and npm are needed (apt-get install nodejs npm)")
    assert npm is not None
    pins = {name: (PINS / name).read_bytes() for name in ("package.json", "package-lock.json")}
    folder = CACHE / hashlib.sha256(b"".join(pins.values())).hexdigest()[:16]
    stamp = folder / "installed"
    if not stamp.exists():
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "lock", "w") as lock:  # one install at a time (parallel test runs share the cache)
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not stamp.exists():
                for name, content in pins.items():
                    (folder / name).write_bytes(content)
                done = subprocess.run(
                    [npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts", "--loglevel=error"],
                    cwd=folder,
                    capture_output=True,
                    text=True,
                    timeout=600,
                )
                _need(done.returncode == 0, f"npm ci of {PINS} failed: {(done.stdout + done.stderr)[-2000:]}")
                stamp.write_text(subprocess.run([node or "node", "--version"], capture_output=True, text=True).stdout)
    return folder / "node_modules" / ".bin"


@dataclass
class Generated:
    folder: Path  # schema.d.ts and the .ts files
    tools: Path
    document: dict[str, Any]
    samples: dict[str, list[tuple[dict[str, Any], Any]]]  # op → (body, answer): single and batch, then the variants

    def tsc(self, *files: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(self.tools / "tsc"), *TSC_FLAGS, *files], cwd=self.folder, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def generated(tools: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Generated]:
    folder = tmp_path_factory.mktemp("typescript")
    with TestClient(create_app(Settings(data_dir=folder / "data"))) as client:
        document = write_document(client, folder)
        samples = {op: answers(client, op) for op in COMPUTE_OPS}
    done = subprocess.run(
        [str(tools / "openapi-typescript"), str(document), *GENERATOR_FLAGS, "--output", str(folder / "schema.d.ts")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    (folder / "routes.ts").write_text(routes_ts())
    yield Generated(folder, tools, json.loads(document.read_text()), samples)


def name(op: str) -> str:
    return op.replace("-", "_")


def routes_ts() -> str:
    """Two types per compute route: its JSON request body, and its 200 JSON answer (the union of the two forms)."""
    lines = ['import type { components, paths } from "./schema";', "", 'export type Pose = components["schemas"]["PoseOut"];']
    for op in COMPUTE_OPS:
        lines.append(f'export type Request_{name(op)} = paths["{route(op)}"]["post"]["requestBody"]["content"]["application/json"];')
        lines.append(f'export type Answer_{name(op)} = paths["{route(op)}"]["post"]["responses"]["200"]["content"]["application/json"];')
    return "\n".join(lines) + "\n"


TYPES = ", ".join(f"{kind}_{name(op)}" for op in COMPUTE_OPS for kind in ("Request", "Answer"))
HEADER = ['import type { components } from "./schema";', f'import type {{ Pose, {TYPES} }} from "./routes";', ""]


def forms(document: dict[str, Any], op: str) -> dict[str, str]:
    """form → the schema's name, from the discriminator of the route's 200 answer."""
    schema = document["paths"][route(op)]["post"]["responses"]["200"]["content"]["application/json"]["schema"]
    assert schema["discriminator"]["propertyName"] == "form", op
    return {form: ref.removeprefix("#/components/schemas/") for form, ref in schema["discriminator"]["mapping"].items()}


def constant(op: str, label: str, value: Any, kind: str = "Answer") -> str:
    return f"export const {name(op)}_{label}: {kind}_{name(op)} = {json.dumps(value, indent=1)};"


def reader(op: str, schemas: dict[str, str]) -> str:
    """A function that narrows on ``form`` and reads each form whole and by its distinguishing field."""
    field, batch_type, single_type = NARROWED[op]
    return f"""export function read_{name(op)}(a: Answer_{name(op)}): void {{
  if (a.form === "batch") {{
    const whole: components["schemas"]["{schemas["batch"]}"] = a;
    const {field}: {batch_type} = a.{field};
  }} else {{
    const whole: components["schemas"]["{schemas["single"]}"] = a;
    const {field}: {single_type} = a.{field};
  }}
}}"""


def answers_ts(generated: Generated) -> str:
    lines = list(HEADER)
    for op in COMPUTE_OPS:
        lines.append(reader(op, forms(generated.document, op)))
        for k, (body, answer) in enumerate(generated.samples[op]):
            form = "batch" if is_batch(body) else "single"
            assert answer["form"] == form, (op, body)
            lines += [constant(op, f"request_{k}", body, "Request"), constant(op, f"{form}_{k}", answer), f"read_{name(op)}({name(op)}_{form}_{k});"]
        lines.append("")
    return "\n".join(lines)


def errors(output: str) -> dict[str, list[str]]:
    """tsc's messages by file (``file(line,col): error TSnnnn: …``)."""
    found: dict[str, list[str]] = {}
    for line in output.splitlines():
        match = re.match(r"(\S+?\.ts)\(\d+,\d+\): error (TS\d+: .*)", line)
        if match:
            found.setdefault(match[1], []).append(match[2])
    return found


def test_real_answers_of_every_compute_route_compile_against_the_generated_types(generated: Generated) -> None:
    assert set(NARROWED) == set(COMPUTE_OPS)
    (generated.folder / "answers.ts").write_text(answers_ts(generated))
    done = generated.tsc("answers.ts")
    assert done.returncode == 0, done.stdout + done.stderr


def test_wrong_answers_and_unnarrowed_reads_do_not_compile(generated: Generated) -> None:
    (single, jacobian), (_, jacobian_batch) = generated.samples["jacobian"][:2]
    assert not is_batch(single)
    negatives = {
        # a number of the Jacobian sent as a string
        "wrong_field_type.ts": [constant("jacobian", "single", {**jacobian, "jacobian": [[str(jacobian["jacobian"][0][0])], *jacobian["jacobian"][1:]]})],
        # a field the schema does not declare
        "unknown_field.ts": [constant("jacobian", "single", {**jacobian, "jacobians": jacobian["jacobian"]})],
        # a batch answer whose form says single
        "batch_labelled_single.ts": [constant("jacobian", "batch", {**jacobian_batch, "form": "single"})],
        # a request field the service does not take
        "unknown_request_field.ts": [constant("jacobian", "request", {**single, "colour": "red"}, "Request")],
    }
    for op in COMPUTE_OPS:  # the batch form's field read without `if (a.form === "batch")`
        field, batch_type, _ = NARROWED[op]
        negatives[f"unnarrowed_{name(op)}.ts"] = [f"export function read(a: Answer_{name(op)}): {batch_type} {{ return a.{field}; }}"]
    for file, body in negatives.items():
        (generated.folder / file).write_text("\n".join([*HEADER, *body, ""]))
    done = generated.tsc(*negatives)
    assert done.returncode != 0
    found = errors(done.stdout)
    assert set(found) == set(negatives), done.stdout  # each file fails, and for what it holds (no other file is checked)
    assert any("Type 'string' is not assignable to type 'number" in m for m in found["wrong_field_type.ts"]), found
    assert any("jacobians" in m and "does not exist" in m for m in found["unknown_field.ts"]), found
    assert any('"single"' in m for m in found["batch_labelled_single.ts"]), found
    assert any("colour" in m and "does not exist" in m for m in found["unknown_request_field.ts"]), found
