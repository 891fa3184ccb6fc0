"""The application: settings, registry, routers, error handlers."""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import anyio
import pinocchio as pin
from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic.json_schema import models_json_schema
from starlette.types import Receive, Scope, Send

from . import __version__, metrics
from .api.answers.budget import AnswerBudget
from .api.edge.direct import direct_routes
from .api.edge.edge import Edge
from .api.edge.limits import BodyBudget, BodyLimits
from .api.edge.methods import AllowTable
from .api.openapi.docs import CONTACT, LICENSE, TAGS, add_docs, operation_id, polish
from .api.requests.deps import RegistryDep, require_compute
from .api.requests.parsing import ParseProcesses
from .api.requests.schemas import COMPUTE_REQUESTS, Health
from .api.requests.validation import validation_detail
from .api.routes import collisions, compute, dynamics, ik, robots, stream, transforms, visual
from .api.routes.robots import PACKAGE_FORM_BYTES
from .api.routes.stream import Streams
from .api.scheduling.parallel import IKProcesses
from .config import Settings, get_settings, kernel_threads
from .errors import Busy, KinserveError, StorageError, StoreUnavailable, forget_tracebacks
from .kinematics import core
from .registry.archive import ArchiveLimits
from .registry.meshcache import MeshCache
from .registry.registry import Registry, open_store, record_bytes
from .registry.urdf import UrdfLimits

PARSERS_START_SECONDS = 30.0  # longest startup waits for the parse worker processes (then they start in the background)
WEB_DIR = Path(__file__).resolve().parent / "web"  # the page at / (a client of the public endpoints)

DESCRIPTION = """
Forward kinematics, Jacobians (world / local / spatial / any frame; geometric or
analytical), twist and wrench transforms, inverse velocity, inverse kinematics,
static torques, conditioning and rigid-body dynamics (inverse and forward
dynamics, mass matrix, Coriolis matrix, gravity with payloads) for URDF,
Denavit–Hartenberg and built-in robots, computed by Pinocchio and
cross-checked against a textbook reference.

Conventions: SI units; twist = [vx, vy, vz, wx, wy, wz]; wrench = [fx, fy, fz,
nx, ny, nz]; matrices row-major; quaternion [x, y, z, w]; rpy = [roll, pitch,
yaw] with R = Rz(yaw)·Ry(pitch)·Rx(roll). Every compute endpoint takes `q` or a
batch `qs`.

Big batches: `Accept: application/x-npy` answers the main array as a NumPy .npy
file, and `Content-Type: application/x-npy` sends the configurations as one
((dof,) for `q`, (B, dof) for `qs`) with the other fields in the query string.

Control loops: `GET /robots/{robot_id}/stream` is a WebSocket (OpenAPI does not
describe WebSockets, so it is not listed below). Each message is a JSON object
`{"op": "fk" | "jacobian" | "velocity" | "inverse-velocity" | "torques" |
"conditioning" | "ik" | "inverse-dynamics" | "mass-matrix" | "dynamics-terms" |
"forward-dynamics", …that POST route's body}`, e.g.
`{"op": "jacobian", "q": [0, -1.57, 1.57, 0, 0, 0]}`; each answer is that route's
JSON answer, in order, or `{"status": 4xx, "detail": …}` (the stream stays open).
The same token, limits and costs as the POST routes; at most 8 messages wait
unanswered (the stream stops reading beyond), a stream idle for
`KINSERVE_STREAM_IDLE_SECONDS` (60) closes with code 4408, and a worker holds at most
`KINSERVE_MAX_STREAMS` (64) streams. A refused stream gets an HTTP answer instead
of the handshake: 401 (token), 404 (unknown robot), 503 (too many streams). Python:
`with Client(url).robot("ur5").stream() as s: J = s.jacob0(q)`.
"""


def tune_gc() -> None:
    """Stop the cyclic GC from rescanning the startup heap while a big batch allocates.

    Parsing a 1000-configuration body, or answering it in JSON, allocates
    thousands of lists; with CPython's default thresholds each request set off
    collections that walked every object imported at startup (Pinocchio,
    FastAPI, pydantic), ~1 ms per request. Freezing the startup heap and
    collecting the young generation every 100 000 allocations instead of 700
    took a batch-1000 `/jacobian` from 5.4 to 3.8 ms of server CPU (bench/).
    """
    gc.collect()
    gc.freeze()
    gc.set_threshold(100_000, 50, 100)


def openapi_document(app: FastAPI) -> dict[str, Any]:
    """FastAPI's document, plus the schemas of the compute request bodies, which a dependency reads
    (:mod:`app.api.requests.bodies`) and the routes reference by name."""
    if app.openapi_schema is None:
        document = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
            openapi_version=app.openapi_version,
            tags=app.openapi_tags,
            contact=app.contact,
            license_info=app.license_info,
        )
        _, defs = models_json_schema(
            [(model, "validation") for model in COMPUTE_REQUESTS], ref_template="#/components/schemas/{model}"
        )
        schemas = document.setdefault("components", {}).setdefault("schemas", {})
        for name, schema in defs.get("$defs", {}).items():
            schemas.setdefault(name, schema)
        app.openapi_schema = polish(document)
    return app.openapi_schema


class Service(FastAPI):
    """The app: FastAPI behind one edge layer (:class:`app.api.edge.edge.Edge`), which every HTTP request passes
    first and which serves the compute routes itself; everything else, and every WebSocket, goes on to FastAPI's own
    stack (its error and body-limit middlewares, the router)."""

    edge: Edge | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self.edge is None or scope["type"] != "http":
            await super().__call__(scope, receive, send)
            return
        scope["app"] = self
        await self.edge(scope, receive, send)

    async def stack(self, scope: Scope, receive: Receive, send: Send) -> None:
        """FastAPI's own handling of a request, past the edge."""
        await super().__call__(scope, receive, send)


def create_app(settings: Settings | None = None) -> Service:
    settings = settings or get_settings()
    core.configure(settings.core, kernel_threads(settings), settings.threads is None)  # per process: KINSERVE_CORE, KINSERVE_THREADS

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        logging.getLogger("kinserve").setLevel(settings.log_level.upper())
        tune_gc()
        # before the first request: ready for the first big body, and the process tree (and its memory) complete
        await anyio.to_thread.run_sync(app.state.parse_processes.start, PARSERS_START_SECONDS)
        with metrics.serving():  # with several workers: this one's process metrics and live gauges in every scrape
            yield

    app = Service(
        title="kinserve",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,  # served from the package's assets instead of a CDN (app/api/openapi/docs.py)
        redoc_url=None,
        openapi_url=None,  # rendered once and served by app/api/openapi/docs.py
        openapi_tags=TAGS,
        contact=CONTACT,
        license_info=LICENSE,
        generate_unique_id_function=operation_id,
    )
    # Cheap to create (models are built on first use), so it exists even where lifespan does not run.
    limits = UrdfLimits(
        settings.max_urdf_bytes, settings.max_links, settings.max_joints, settings.max_dof, settings.max_name_chars, settings.max_collision_pairs
    )
    archive_limits = ArchiveLimits(settings.max_package_files, settings.max_package_unpacked_bytes)
    registry = Registry(
        settings.data_dir,
        limits,
        settings.max_robots,
        model_cache_bytes=settings.model_cache_bytes,
        store=open_store(settings, record_bytes(limits, archive_limits.max_files)),
        archive_limits=archive_limits,
        mesh_cache=MeshCache(settings.mesh_cache_dir or settings.data_dir / "mesh-cache", settings.mesh_cache_bytes),
    )
    app.state.registry = registry
    app.state.settings = settings
    app.state.answer_budget = AnswerBudget(settings.max_pending_answer_bytes)  # one per worker process
    app.state.body_budget = BodyBudget(settings.max_pending_body_bytes)  # big bodies and stream messages held
    app.state.streams = Streams.of(settings)  # the open streams of this worker, and their messages in flight
    app.state.ik_processes = IKProcesses.shared(settings.ik_processes, 2 * settings.max_compute_seconds + 5)  # started on first use
    app.state.parse_processes = ParseProcesses.shared(settings.body_parsers)  # started by the lifespan, or the first big body
    metrics.watch_cache(registry.cache_info)

    @app.exception_handler(KinserveError)
    async def kinserve_error(request: Request, exc: KinserveError) -> JSONResponse:
        if isinstance(exc, StoreUnavailable | StorageError):
            error = "unavailable" if isinstance(exc, StoreUnavailable) else "storage"
            metrics.STORE_ERRORS.labels(registry.store.backend, error).inc()
        headers = {"Retry-After": str(exc.retry_after)} if isinstance(exc, Busy) else None
        forget_tracebacks(exc)
        return JSONResponse({"detail": exc.message}, status_code=exc.status_code, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        forget_tracebacks(exc)
        return JSONResponse({"detail": validation_detail(exc)}, status_code=422)

    @app.get("/health", response_model=Health, tags=["service"], summary="Liveness and versions")
    async def health(registry: RegistryDep) -> dict[str, object]:
        """Answers 200 whenever the service runs: its version, Pinocchio's, how many robots are loaded and whether
        the robot store (the data directory, or the object store of `KINSERVE_STORE`) can be used (`store`). Never
        needs a token; with an object store the count and status are at most `KINSERVE_STORE_TTL` seconds old.
        `core` says which core computes batches of forward kinematics, Jacobians, dynamics, IK and self-collision checks
        (`KINSERVE_CORE`)."""
        return {
            "status": "ok",
            "version": __version__,
            "pinocchio_version": pin.__version__,
            "robots": registry.store.count(),
            "store": registry.store.status(),
            "core": core.in_use(),
        }

    # Not in the OpenAPI document on purpose: it is Prometheus' text format for scrapers, not part of the JSON API.
    # Open like /health (route templates and counts only), unless KINSERVE_PROTECT_COMPUTE asks for the token.
    @app.get("/metrics", include_in_schema=False, dependencies=[Depends(require_compute)])
    async def prometheus_metrics() -> Response:
        return Response(metrics.exposition(), media_type=metrics.CONTENT_TYPE_LATEST)

    @app.get("/", include_in_schema=False)
    async def index() -> Response:
        return FileResponse(WEB_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")
    add_docs(app)

    app.include_router(robots.router)
    app.include_router(visual.router)
    app.include_router(compute.router)
    app.include_router(dynamics.router)
    app.include_router(ik.router)
    app.include_router(collisions.router)
    app.include_router(stream.router)
    app.include_router(transforms.router)
    app.openapi = lambda: openapi_document(app)  # type: ignore[method-assign]
    if settings.cors_origins:  # its middleware answers preflights and adds its headers: every request through it
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"], allow_headers=["*"])
    body_limits = BodyLimits(
        max_bytes=settings.max_body_bytes,
        inline_bytes=settings.inline_body_bytes,
        max_pending_bytes=settings.max_pending_body_bytes,
        budget=app.state.body_budget,
        path_max_bytes={"/robots/package": max(settings.max_body_bytes, settings.max_package_bytes + PACKAGE_FORM_BYTES)},
    )
    app.edge = Edge(
        app.stack,
        body_limits,
        AllowTable(app.router.routes),
        direct=None if settings.cors_origins else direct_routes(app.router.routes),
        handlers=app.exception_handlers,
    )
    return app
