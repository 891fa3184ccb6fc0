"""Imports point one way: api → kinematics/registry → pinocchio, and inside app/api/ from the routes down through its
parts; the reference module uses numpy only."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parents[1] / "app"


def imports(folder: str) -> set[str]:
    names: set[str] = set()
    for path in (APP / folder).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                names.add("." * node.level + (node.module or "").split(".")[0])
    return names


def test_reference_uses_numpy_and_the_standard_library_only() -> None:
    found = imports("reference")
    third_party = {n for n in found if not n.startswith(".") and n not in sys.stdlib_module_names and n != "__future__"}
    assert third_party == {"numpy"}
    assert not any(n.startswith("..") for n in found), "reference imports nothing else from app"


@pytest.mark.parametrize("folder", ["kinematics", "registry"])
def test_domain_layers_know_nothing_of_http(folder: str) -> None:
    assert not imports(folder) & {"fastapi", "starlette", "uvicorn", "..api"}


def test_kinematics_takes_arrays_not_schemas() -> None:
    """Robot sources are validated once, by the registry's pydantic models (app/registry/sources.py); the
    kinematics layer sees Pinocchio models and arrays only."""
    assert "pydantic" not in imports("kinematics")


def _modules(nodes: list[ast.AST]) -> set[str]:
    """The top-level names of the third-party modules that ``nodes`` import."""
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            found.add((node.module or "").split(".")[0])
    return {n for n in found if n not in sys.stdlib_module_names and n != "__future__"}


def _run_at_import(tree: ast.Module) -> list[ast.AST]:
    """The statements of a module that run when it is imported: all but function bodies and ``if TYPE_CHECKING:``."""
    found: list[ast.AST] = []
    pending: list[ast.AST] = list(tree.body)
    while pending:
        node = pending.pop()
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            pending.extend(node.orelse)
            continue
        found.append(node)
        pending.extend(ast.iter_child_nodes(node))
    return found


def test_the_client_needs_httpx_and_numpy_only() -> None:
    """`kinserve/` (the Python client) installs without the service: httpx, numpy and the standard library at
    import; its optional extra (`xacro`, for `load_xacro`), `websockets` (for `robot.stream()`) and spatialmath
    (for `fkine(..., as_se3=True)`; a type checker's name for SE3) only inside the functions that use them."""
    at_import: set[str] = set()
    anywhere: set[str] = set()
    for path in (APP.parent / "kinserve").rglob("*.py"):
        tree = ast.parse(path.read_text())
        at_import |= _modules(_run_at_import(tree))
        anywhere |= _modules(list(ast.walk(tree)))
    assert at_import == {"httpx", "numpy"}, at_import
    assert anywhere == {"httpx", "numpy", "xacro", "websockets", "spatialmath"}, anywhere


def _app_imports() -> dict[str, set[str]]:
    """Each module of app/ and the app modules it imports at run time (``if TYPE_CHECKING:`` blocks left out)."""
    modules = {".".join(p.relative_to(APP.parent).with_suffix("").parts).removesuffix(".__init__"): p for p in APP.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        tree = ast.parse(path.read_text())
        typing_only = {
            id(n) for block in ast.walk(tree) if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test) for n in ast.walk(block)
        }
        found: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
                target = ".".join([*base, *([node.module] if node.module else [])])
                found |= {t for t in (target, *(f"{target}.{a.name}" for a in node.names)) if t in modules}
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name in modules}
        graph[name] = found - {name}
    return graph


# The parts of app/api/ (docs/layout.md, "How the code is arranged") and the parts each may import: every arrow
# points down, from the routes to the edge and the OpenAPI document, to reading requests, to scheduling compute
# and writing answers. The edge knows the routes only as the app's route table, never by import.
API_PARTS: dict[str, set[str]] = {
    "routes": {"edge", "openapi", "requests", "scheduling", "answers"},
    "edge": {"openapi"},
    "openapi": {"requests"},
    "requests": {"scheduling", "answers"},
    "scheduling": set(),
    "answers": set(),
}


def test_every_module_of_the_http_layer_is_in_one_of_its_parts() -> None:
    loose = [m for m in _app_imports() if m.startswith("app.api.") and m.split(".")[2] not in API_PARTS]
    assert not loose, f"{loose}: put each in the part of app/api/ whose job it does (docs/layout.md)"


def test_the_parts_of_the_http_layer_import_downwards_only() -> None:
    """routes → edge, openapi → requests → scheduling, answers; nothing in app/api/ imports a part above its own."""
    wrong = sorted(
        f"{name} → {target}"
        for name, targets in _app_imports().items()
        if name.startswith("app.api.")
        for target in targets
        if target.startswith("app.api.")
        and (part := name.split(".")[2]) != (other := target.split(".")[2])
        and other not in API_PARTS.get(part, set())
    )
    assert not wrong, wrong


def test_no_module_of_the_service_imports_itself_through_others() -> None:
    """No import circle (the store protocol and its checks are in app/registry/records.py, which both backends import)."""
    graph = _app_imports()
    circles = []
    for start in graph:
        stack, seen = [(start, [start])], set()
        while stack:
            node, path = stack.pop()
            for nxt in graph[node]:
                if nxt == start:
                    circles.append(" → ".join([*path, start]))
                elif nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, [*path, nxt]))
    assert not circles, circles[:5]
