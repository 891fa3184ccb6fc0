"""The browsable API documentation: Swagger UI at ``/docs`` and ReDoc at ``/redoc``, from files installed with
the package, and the finishing touches of the OpenAPI document they show.

The assets are vendored from npm by ``scripts/vendor_docs.sh`` (pinned versions and checksums in
``app/web/vendor/VERSIONS``, each package's licence beside it) and served from ``/static/vendor/``: the pages
work without internet and load scripts from this origin only, under a Content-Security-Policy
(:mod:`app.api.edge.headers`). Swagger UI starts from ``/static/swagger-init.js`` rather than an inline
script; ReDoc starts itself from its ``<redoc spec-url>`` element.
"""

from __future__ import annotations

import json
from html import escape
from typing import Any

import orjson
from fastapi import FastAPI, Request, Response
from fastapi.responses import HTMLResponse

from ..requests.schemas import ERROR_RESPONSES
from .field_examples import add_field_examples

VENDOR = "/static/vendor"
ERROR_SCHEMA = {"$ref": "#/components/schemas/ErrorOut"}
UNPROCESSABLE = str(ERROR_RESPONSES[422]["description"])
SWAGGER_PATH, REDOC_PATH, OPENAPI_PATH = "/docs", "/redoc", "/openapi.json"
MAX_RENDERED = 8  # mount points whose rendered OpenAPI document is kept

SWAGGER_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title} – Swagger UI</title>
<link rel="icon" type="image/png" href="{root}{vendor}/swagger-ui/favicon-32x32.png">
<link rel="stylesheet" href="{root}{vendor}/swagger-ui/swagger-ui.css">
</head>
<body>
<div id="swagger-ui"></div>
<script src="{root}{vendor}/swagger-ui/swagger-ui-bundle.js"></script>
<script src="{root}/static/swagger-init.js" data-openapi-url="{root}{openapi}"></script>
</body>
</html>
"""

REDOC_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title} – ReDoc</title>
<link rel="icon" type="image/png" href="{root}{vendor}/swagger-ui/favicon-32x32.png">
</head>
<body>
<redoc spec-url="{root}{openapi}"></redoc>
<script src="{root}{vendor}/redoc/redoc.standalone.js"></script>
</body>
</html>
"""


def add_docs(app: FastAPI) -> None:
    """Serve ``/docs`` and ``/redoc`` from the packaged assets (create the app with ``docs_url=redoc_url=None``),
    and ``/openapi.json`` rendered once (create it with ``openapi_url=None``): FastAPI's own route encodes the
    whole document again for every request, ≈ 5 ms on the event loop each (a HEAD flood of it took a twentieth
    of the loop's time under ``bench/load.py --attack``)."""
    app.openapi_url = OPENAPI_PATH
    rendered: dict[str, bytes] = {}  # root_path → the document's bytes (one per mount point: a handful at most)

    @app.get(OPENAPI_PATH, include_in_schema=False)
    async def openapi(request: Request) -> Response:
        root = request.scope.get("root_path", "").rstrip("/")
        body = rendered.get(root)
        if body is None:
            document = app.openapi()
            if root and app.root_path_in_servers and root not in {s.get("url") for s in document.get("servers", [])}:
                document = {**document, "servers": [{"url": root}, *document.get("servers", [])]}  # as FastAPI's route
            body = orjson.dumps(document)
            if len(rendered) < MAX_RENDERED:
                rendered[root] = body
        return Response(body, media_type="application/json")

    def page(template: str, request: Request) -> HTMLResponse:
        root = escape(request.scope.get("root_path", "").rstrip("/"), quote=True)
        html = template.format(title=escape(app.title), root=root, vendor=VENDOR, openapi=escape(app.openapi_url or ""))
        return HTMLResponse(html)

    @app.get(SWAGGER_PATH, include_in_schema=False)
    async def swagger_ui(request: Request) -> HTMLResponse:
        return page(SWAGGER_PAGE, request)

    @app.get(REDOC_PATH, include_in_schema=False)
    async def redoc(request: Request) -> HTMLResponse:
        return page(REDOC_PAGE, request)


def polish(document: dict[str, Any]) -> dict[str, Any]:
    """Finishing touches FastAPI's generator cannot be told. It adds a generic 422 (its HTTPValidationError
    schema) to every operation with parameters that does not declare one: an operation without a body cannot
    answer 422 (a robot id is any string), so it loses it; one with a body gets the service's {"detail"} form.
    The schemas only that 422 used go too, and every field without an example gets one (:mod:`.field_examples`)."""
    for operations in document.get("paths", {}).values():
        for operation in operations.values():
            answer = operation.get("responses", {}).get("422", {})
            schema = answer.get("content", {}).get("application/json", {}).get("schema", {})
            if schema.get("$ref", "").endswith("/HTTPValidationError"):
                if "requestBody" in operation:
                    operation["responses"]["422"] = {"description": UNPROCESSABLE, "content": {"application/json": {"schema": ERROR_SCHEMA}}}
                else:
                    del operation["responses"]["422"]
    schemas = document.get("components", {}).get("schemas", {})
    used = json.dumps(document.get("paths", {}))
    for name in ("HTTPValidationError", "ValidationError"):  # the second is used by the first only
        if name in schemas and f'"#/components/schemas/{name}"' not in used:
            del schemas[name]
    add_field_examples(schemas)  # an example for every field
    return document


TAGS: list[dict[str, Any]] = [
    {"name": "service", "description": "Liveness, versions and the state of the data directory."},
    {
        "name": "robots",
        "description": "The robots the service knows: the built-in catalog (DH tables in `robots/` and every URDF "
        "example-robot-data ships that builds, addressable by name without loading), and robots loaded from a URDF document or file "
        "or a DH table. A loaded robot's id is derived from its content, so loading the same source twice answers "
        "200 with the same id; loaded robots survive a restart.",
    },
    {
        "name": "kinematics",
        "description": "Computations at joint values `q` (or a batch `qs`) of one robot: forward kinematics, "
        "Jacobians, twists from joint rates and back, static torques, conditioning, and twists or wrenches moved "
        "between the robot's frames. SI units; twists [vx, vy, vz, wx, wy, wz], wrenches [fx, fy, fz, nx, ny, nz]. "
        "`reference` says how 6-vectors are expressed: `world` (origin of `frame`, world axes; Pinocchio "
        "LOCAL_WORLD_ALIGNED, Corke's jacob0), `local` (origin and axes of `frame`; LOCAL, jacobe) or `spatial` "
        "(body point at the world origin, world axes; WORLD).",
    },
    {
        "name": "dynamics",
        "description": "Rigid-body dynamics at (q, q̇, q̈) of one robot with inertial data (URDF `<inertial>` or DH "
        "`m`, `r`, `I`): inverse dynamics τ = M·q̈ + C·q̇ + g + Jᵀ·F (RNEA), the mass matrix (CRBA), the terms M, C, g "
        "and C·q̇ + g, and forward dynamics (ABA). Gravity `gravity_vector` in world axes (default [0, 0, −9.81] "
        "m/s²); a `payload` is a rigid body fixed to a frame for one request.",
    },
    {
        "name": "ik",
        "description": "Inverse kinematics: joint values that put a frame (or a tool point on it) at target poses in "
        "the world, within the joint limits; a batch of `targets` is solved together.",
    },
    {
        "name": "collisions",
        "description": "Self-collision and obstacle checks at q with Pinocchio's collision module (coal): the URDF's "
        "`<collision>` shapes or a DH table's link capsules, the SRDF's pairs (else adjacent + sampled), obstacles and "
        "allowed contacts brought by each request, distances with witness points. `/ik` takes the same scene with "
        "`avoid_collisions`.",
    },
    {
        "name": "transforms",
        "description": "The 6×6 maps that move a twist or a wrench between two frames given their relative pose "
        "ᴬT_B, no robot needed (Craig's velocity and force transforms; Pinocchio's `SE3.action` / `dualAction`).",
    },
]
CONTACT = {"name": "kinserve maintainers (issues in the kinserve repository)"}
LICENSE = {"name": "BSD-3-Clause", "identifier": "BSD-3-Clause"}


def operation_id(route: Any) -> str:
    """A route's operationId: its name (the endpoint function's, or the ``name=`` its decorator gives), which
    is short and stable, e.g. ``jacobian``, instead of FastAPI's ``jacobian_robots__robot_id__jacobian_post``."""
    return str(route.name)
