"""Settings, read from the environment with the prefix ``KINSERVE_`` (e.g. ``KINSERVE_PORT=8001``)."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Every knob of the service; each limit is named in the error it causes."""

    model_config = SettingsConfigDict(env_prefix="KINSERVE_", env_file=None, extra="ignore")

    host: str = Field("127.0.0.1", description="address to listen on (0.0.0.0 in the Docker image)")
    port: int = Field(8000, ge=1, le=65535)
    workers: int = Field(1, ge=1, le=64, description="worker processes sharing the data directory")
    data_dir: Path = Field(Path("data"), description="where loaded robots are stored (one JSON file each)")
    log_level: str = Field("info", pattern="^(critical|error|warning|info|debug|trace)$")
    max_body_bytes: int = Field(16_000_000, ge=1024, description="largest request body, bytes (413 beyond)")
    inline_body_bytes: int = Field(
        512 * 1024,
        ge=0,
        description="JSON compute bodies up to this size, bytes, are parsed on the event loop (about 5 ms, one thread "
        "switch interval, at ~100 MB/s); bigger ones in a thread, KINSERVE_BODY_PARSERS at a time",
    )
    body_parsers: int = Field(
        1,
        ge=0,
        le=64,
        description="worker processes per server worker that parse JSON bodies over KINSERVE_INLINE_BODY_BYTES (orjson "
        "and pydantic hold the GIL while they parse, so in a thread a parse stops the event loop; ~100 MiB each, "
        "started on the first such body); 0: parse them in a thread, one at a time",
    )
    max_pending_body_bytes: int = Field(
        64 * 2**20,
        ge=0,
        description="per worker process, bytes of request bodies over KINSERVE_INLINE_BODY_BYTES held at once, from "
        "their first byte until their request ends (buffered, parsed, waiting or computing); a body that would pass it "
        "answers 503 with Retry-After, before it is read when it declares its Content-Length; one body is always taken",
    )
    max_urdf_bytes: int = Field(2_000_000, ge=1024, description="largest URDF document, bytes")
    max_package_bytes: int = Field(
        32 << 20,
        ge=1024,
        description="largest robot package archive (POST /robots/package's `file`, compressed), bytes; its request body "
        "may be this plus 1 MiB, whatever KINSERVE_MAX_BODY_BYTES says",
    )
    max_package_unpacked_bytes: int = Field(
        64 << 20,
        ge=1024,
        description="most bytes a package archive's files may add up to once unpacked (declared and actual: reading "
        "stops at the bound), bytes; also the largest mesh file read back from the store",
    )
    max_package_files: int = Field(1000, ge=1, le=100_000, description="most members (files and folders) a package archive may have")
    mesh_cache_dir: Path | None = Field(
        None,
        description="where each process keeps local copies of packages' mesh files, fetched from the store on first "
        "use (default: <KINSERVE_DATA_DIR>/mesh-cache)",
    )
    mesh_cache_bytes: int = Field(
        1 << 30,
        ge=1 << 20,
        description="bytes of mesh files KINSERVE_MESH_CACHE_DIR holds before the least recently used are removed "
        "(never one used in the last 5 minutes), bytes",
    )
    max_links: int = Field(1000, ge=1, description="most links a URDF may have")
    max_joints: int = Field(1000, ge=1, description="most joints a URDF may have")
    max_batch: int = Field(10_000, ge=1, description="most configurations in one `qs` batch")
    max_robots: int = Field(1000, ge=1, description="most robots kept in the data directory")
    list_page_bytes: int = Field(
        1 << 20,
        ge=4096,
        description="a page of GET /robots ends once its summaries pass this many bytes (JSON; at least one summary "
        "a page; default 1 MiB)",
    )
    max_frames: int = Field(256, ge=1, description="most frames named in one request (`frames`)")
    max_obstacles: int = Field(256, ge=0, description="most obstacles in one request's scene (/collisions, /ik)")
    max_collision_pairs: int = Field(
        10_000, ge=1, description="most self-collision pairs a robot's collision model checks (before the sampled ones are dropped)"
    )
    max_answer_bytes: int = Field(64 * 2**20, ge=2**16, description="largest estimated answer of one request, bytes")
    max_work_bytes: int = Field(256 * 2**20, ge=2**20, description="largest estimated working memory of one request, bytes")
    max_compute_seconds: float = Field(30.0, gt=0, description="longest estimated compute time of one request, s")
    compute_threads: int = Field(2, ge=1, le=64, description="compute requests that run at once in the thread pool")
    core: str = Field(
        "auto",
        pattern="^(auto|compiled|numpy)$",
        description="which core computes batches of forward kinematics, Jacobians, dynamics, IK and self-collision "
        "checks: `auto` (the compiled core, app/kinematics/_core, where it is installed and takes the robot's model; else "
        "the numpy path), `compiled` "
        "(the same, but the service does not start without it) or `numpy` (the loop over Pinocchio's Python "
        "calls, the reference); GET /health says which is in use",
    )
    threads: int | None = Field(
        None,
        ge=1,
        le=64,
        description="threads one compiled-core call splits a batch over (GIL released), whatever else computes. "
        "Default: the cores this process may use divided by KINSERVE_WORKERS (its share of the cores), less one for "
        "each other compute request of this process computing at that moment, at least 1: a batch alone takes the "
        "worker's cores, two at once take one each",
    )
    robots_dir: Path | None = Field(None, description="folder of built-in DH tables (default: the installed robots/)")
    api_token: SecretStr | None = Field(
        None, description="if set, loading/uploading/deleting robots needs `Authorization: Bearer <token>`"
    )
    protect_compute: bool = Field(False, description="with api_token set, compute endpoints need the token too")
    cors_origins: list[str] = Field(default_factory=list, description="origins allowed by CORS (JSON list)")
    max_dof: int = Field(64, ge=1, description="most degrees of freedom a robot may have; pin.Data grows like n³")
    max_name_chars: int = Field(256, ge=1, description="longest robot, link or joint name in a URDF, characters")
    max_header_bytes: int = Field(16_384, ge=1024, description="largest request line + headers, bytes (431 and close beyond)")
    header_timeout: float = Field(
        10.0, gt=0, description="seconds a request head may take to arrive, from the connection or its first byte (then closed)"
    )
    body_timeout: float = Field(30.0, gt=0, description="seconds a request body may take to arrive after its head (408 beyond)")
    keepalive_timeout: int = Field(5, ge=1, description="seconds an idle keep-alive connection stays open")
    max_connections: int = Field(
        1000,
        ge=1,
        description="open connections per worker process; at most half the descriptor limit. Beyond it the connection "
        "that has waited longest on its client is closed, or the new one refused with 503 if none is waiting",
    )
    max_streams: int = Field(
        64,
        ge=0,
        description="open WebSocket streams (GET /robots/{id}/stream) per worker process; the next one is refused "
        "with 503 (or closed with 1013 by a server without the denial-response extension). At most half the connection "
        "cap: streams never take every connection slot. 0: no streams",
    )
    max_stream_message_bytes: int = Field(
        1 << 20,
        ge=1024,
        description="largest stream message, bytes (at most KINSERVE_MAX_BODY_BYTES): a bigger one answers 413, and one "
        "64 KiB past it closes the stream (1009). A worker holds at most two such messages per stream beside those it "
        "answers, so streams × 2 × this bounds their read buffers; send big batches as POST requests",
    )
    stream_idle_seconds: float = Field(
        60.0,
        gt=0,
        description="seconds a stream may wait on its client, for its next message with none unanswered or for it to "
        "read an answer, before it is closed (code 4408)",
    )
    max_pending_answer_bytes: int = Field(
        256 * 2**20,
        ge=2**16,
        description="answer bytes per worker process reserved by compute requests admitted and not yet sent, bytes: "
        "a request's estimated answer is reserved at the door and released once its last byte is handed to the "
        "connection or the connection closes; a request that would exceed it answers 503 with Retry-After (one "
        "request alone is always admitted within KINSERVE_MAX_ANSWER_BYTES)",
    )
    min_send_rate: int = Field(
        65_536,
        ge=1,
        description="slowest an answer may drain to its client, bytes/s: a connection whose answer waits in the "
        "server's send buffer and drains less than this rate times KINSERVE_SEND_GRACE over that time is closed",
    )
    send_grace: float = Field(
        10.0, gt=0, description="seconds over which an answer's drain rate is measured against KINSERVE_MIN_SEND_RATE"
    )
    model_cache_bytes: int = Field(
        512 << 20,
        ge=1 << 20,
        description="memory budget of the built-robot cache, bytes (estimated; least recently used evicted beyond; "
        "a robot needing more on its own is refused with 413)",
    )
    store: str = Field(
        "dir",
        pattern=r"^(dir|s3://[a-z0-9][a-z0-9.-]{1,61}[a-z0-9](/[A-Za-z0-9!_.*'()/-]*)?)$",
        description="where robot records live: `dir` (KINSERVE_DATA_DIR, one JSON file each) or "
        "`s3://bucket[/prefix]`, an S3-compatible object store shared by replicas (credentials from the standard "
        "AWS_* variables)",
    )
    s3_endpoint_url: str | None = Field(
        None, description="URL of the S3-compatible store (MinIO, SeaweedFS, Ceph RGW…); unset: AWS_ENDPOINT_URL or AWS S3"
    )
    store_timeout: float = Field(
        5.0,
        gt=0,
        le=120,
        description="seconds one object-store call may take as a whole, its one retry and every byte of its answer "
        "included (then 503); the quota lock's lease is sized from it",
    )
    store_threads: int = Field(
        16,
        ge=1,
        le=32,
        description="object-store calls in flight at once per worker, calls past their KINSERVE_STORE_TIMEOUT that "
        "have not returned yet included (beyond it 503 with Retry-After at once); below the 40 threads that also "
        "serve the routes needing no store",
    )
    store_ttl: float = Field(
        5.0,
        ge=0,
        le=3600,
        description="seconds a replica trusts that a robot it has built is still stored before asking the object "
        "store again: a delete through another replica answers 404 here within this time",
    )
    log_format: str = Field("text", pattern="^(text|json)$", description="`json`: one JSON object per log line")
    ik_processes: int = Field(
        default_factory=lambda: 1 if (os.cpu_count() or 1) >= 2 else 0,
        ge=0,
        le=64,
        description="worker processes that share an IK batch of 128 or more targets with the request's thread "
        "(default 1 on a machine of two or more cores, else 0: none); each adds ~100 MiB",
    )

    @property
    def stream_message_limit(self) -> int:
        """The largest stream message, bytes: KINSERVE_MAX_STREAM_MESSAGE_BYTES within KINSERVE_MAX_BODY_BYTES."""
        return min(self.max_stream_message_bytes, self.max_body_bytes)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, which a container's cpuset narrows)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def kernel_threads(settings: Settings) -> int:
    """Threads one compiled-core call may use at most: ``KINSERVE_THREADS``, else the worker's share of the cores,
    cores // workers, at least 1 (of which each call takes what the other compute requests of its process leave:
    :func:`app.kinematics.core.kernel`)."""
    if settings.threads is not None:
        return settings.threads
    return max(1, usable_cores() // settings.workers)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
