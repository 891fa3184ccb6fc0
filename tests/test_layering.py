"""Imports point one way: api → kinematics/registry → pinocchio; the reference module uses numpy only."""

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
