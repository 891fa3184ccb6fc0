"""Deployment files: the Kubernetes manifests validate against a pinned Kubernetes version (kubernetes-validate,
strict: no unknown fields) and match the image and the memory model; compose.scale.yaml parses and wires two
replicas, the object store and the proxy."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from app.config import Settings
from app.server import MESSAGE_SLACK

ROOT = Path(__file__).resolve().parents[1]
KUBE = ROOT / "deploy" / "kubernetes"
KUBERNETES_VERSION = "1.33.0"  # the version CI validates against (.ci/run)
MIB = 2**20


def manifests() -> dict[str, dict[str, Any]]:
    docs = [doc for path in sorted(KUBE.glob("*.yaml")) for doc in yaml.safe_load_all(path.read_text()) if doc]
    return {doc["kind"]: doc for doc in docs}


def validate(*paths: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "kubernetes_validate", "--strict", "-k", KUBERNETES_VERSION, *map(str, paths)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_the_kubernetes_manifests_validate_against_the_pinned_version() -> None:
    pytest.importorskip("kubernetes_validate")
    paths = sorted(KUBE.glob("*.yaml"))
    assert {p.name for p in paths} >= {"deployment.yaml", "service.yaml", "hpa.yaml", "pdb.yaml", "configmap.yaml", "secret.yaml"}
    done = validate(*paths)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("passed") == len(paths), done.stdout


def test_the_validator_refuses_a_wrong_field(tmp_path: Path) -> None:
    pytest.importorskip("kubernetes_validate")
    bad = tmp_path / "bad.yaml"
    bad.write_text((KUBE / "deployment.yaml").read_text().replace("readOnlyRootFilesystem", "readOnlyRootFS"))
    assert validate(bad).returncode != 0


def _mib(quantity: str) -> float:
    number, unit = re.fullmatch(r"(\d+)(Mi|Gi)", quantity).groups()  # type: ignore[union-attr]
    return int(number) * (1024 if unit == "Gi" else 1)


def test_the_deployment_runs_as_the_image_user_read_only_with_probes_and_a_graceful_stop() -> None:
    pod = manifests()["Deployment"]["spec"]["template"]["spec"]
    [container] = pod["containers"]
    uid = re.search(r"--uid (\d+)", (ROOT / "Dockerfile").read_text()).group(1)  # type: ignore[union-attr]
    assert pod["securityContext"]["runAsUser"] == int(uid) and pod["securityContext"]["runAsNonRoot"] is True
    assert container["securityContext"]["readOnlyRootFilesystem"] is True
    assert container["securityContext"]["capabilities"]["drop"] == ["ALL"]
    assert {m["mountPath"] for m in container["volumeMounts"]} == {"/tmp"}
    for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
        assert container[probe]["httpGet"]["path"] == "/health"
    pre_stop = int(container["lifecycle"]["preStop"]["exec"]["command"][1])
    graceful = int(re.search(r"timeout_graceful_shutdown=(\d+)", (ROOT / "app" / "cli.py").read_text()).group(1))  # type: ignore[union-attr]
    assert pod["terminationGracePeriodSeconds"] >= pre_stop + graceful + 5


def test_the_memory_limit_covers_the_memory_model() -> None:
    kinds = manifests()
    config = kinds["ConfigMap"]["data"]
    resources = kinds["Deployment"]["spec"]["template"]["spec"]["containers"][0]["resources"]
    assert config["KINSERVE_WORKERS"] == "1"
    worst = 200 + int(config["KINSERVE_MODEL_CACHE_BYTES"]) / MIB + int(config["KINSERVE_COMPUTE_THREADS"]) * int(config["KINSERVE_MAX_WORK_BYTES"]) / MIB
    worst += int(config["KINSERVE_MAX_PENDING_ANSWER_BYTES"]) / MIB  # answers admitted and not yet sent
    worst += int(config["KINSERVE_MAX_PENDING_BODY_BYTES"]) / MIB  # big bodies received and not yet answered
    worst += 150 * int(config["KINSERVE_BODY_PARSERS"]) + 150 * int(config["KINSERVE_IK_PROCESSES"])  # worker processes
    worst += int(config["KINSERVE_MAX_STREAMS"]) * 2 * (Settings().stream_message_limit + MESSAGE_SLACK) / MIB  # stream read buffers
    assert worst <= _mib(resources["limits"]["memory"]) - 128
    assert _mib(resources["requests"]["memory"]) >= 200 + int(config["KINSERVE_MODEL_CACHE_BYTES"]) / MIB
    assert kinds["HorizontalPodAutoscaler"]["spec"]["metrics"][0]["resource"]["name"] == "cpu"
    assert kinds["PodDisruptionBudget"]["spec"]["minAvailable"] < kinds["HorizontalPodAutoscaler"]["spec"]["minReplicas"]


def test_the_store_settings_are_real_settings() -> None:
    from app.config import Settings

    kinds = manifests()
    names = set(kinds["ConfigMap"]["data"]) | set(kinds["Secret"]["stringData"])
    fields = {f"KINSERVE_{name.upper()}" for name in Settings.model_fields}
    assert {n for n in names if n.startswith("KINSERVE_")} <= fields
    assert Settings(**{k.removeprefix("KINSERVE_").lower(): v for k, v in kinds["ConfigMap"]["data"].items() if k.startswith("KINSERVE_")})


def test_compose_scale_runs_two_replicas_the_object_store_and_a_proxy() -> None:
    compose = yaml.safe_load((ROOT / "compose.scale.yaml").read_text())
    services = compose["services"]
    assert services["kinserve"]["deploy"]["replicas"] == 2 and services["kinserve"]["read_only"] is True
    env = services["kinserve"]["environment"]
    assert env["KINSERVE_STORE"].startswith("s3://") and env["KINSERVE_S3_ENDPOINT_URL"] == "http://seaweedfs:8333"
    assert "seaweedfs" in services["seaweedfs"]["image"] and "-s3" in services["seaweedfs"]["command"]
    assert services["proxy"]["ports"] == ["8000:8000"]
    for service in services.values():
        for mount in service.get("volumes", []):
            source = mount.split(":")[0]
            assert not source.startswith("./") or (ROOT / source).exists(), source
    nginx = (ROOT / "deploy" / "compose" / "nginx.conf").read_text()
    assert nginx.count("{") == nginx.count("}") and "server kinserve:8000" in nginx and "X-Request-ID" in nginx
    s3 = yaml.safe_load((ROOT / "deploy" / "compose" / "s3.json").read_text())  # JSON is YAML
    assert s3["identities"][0]["credentials"][0]["secretKey"] == env["AWS_SECRET_ACCESS_KEY"]


def test_the_image_installs_yourdfpy_without_trimeshs_extras_and_everything_else_it_needs() -> None:
    """The Dockerfile installs `requirements.py slim` with their dependencies and `no-deps` without: yourdfpy
    alone goes without, and what replaces its dependencies is all it requires itself, with trimesh's core for
    trimesh[easy]; every other dependency of pyproject.toml is installed as `pip install .` would."""
    import importlib.metadata
    import tomllib

    from packaging.markers import default_environment
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import requirements as lister
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    run, slim, no_deps = (lister.requirements(project, what, []) for what in ("run", "slim", "no-deps"))
    assert [lister.name(r) for r in no_deps] == ["yourdfpy"] and set(run) - set(no_deps) <= set(slim)
    instead = {canonicalize_name(Requirement(r).name): Requirement(r) for r in slim if r not in run}
    environment = {**default_environment(), "extra": ""}
    needed = [Requirement(r) for r in importlib.metadata.requires("yourdfpy") or []]
    needed = [r for r in needed if r.marker is None or r.marker.evaluate(environment)]
    for requirement in needed:
        key = canonicalize_name(requirement.name)
        assert key in instead or key in {lister.name(r) for r in slim}, requirement
    assert "easy" in next(r for r in needed if canonicalize_name(r.name) == "trimesh").extras  # what is left out
    assert not instead["trimesh"].extras
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "requirements.py slim" in dockerfile and "--no-deps -r no-deps.txt" in dockerfile
    assert "pip install --no-cache-dir --no-deps /wheels/kinserve-" in dockerfile
    assert "scripts/requirements.py" in (ROOT / ".dockerignore").read_text()
