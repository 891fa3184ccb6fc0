"""`kinserve`: start the HTTP server (settings from flags or KINSERVE_* variables)."""

from __future__ import annotations

import argparse
import os

import uvicorn

from .api.scheduling.workers import start_forkserver
from .config import Settings, get_settings
from .logs import log_config
from .multiprocess import metrics_dir
from .server import MESSAGE_SLACK, PROTOCOL_PATH, WS_PROTOCOL_PATH, raise_nofile_limit

EPILOG = """\
Every other setting is a KINSERVE_* environment variable (limits, API token, CORS origins…; see
docs/configuration.md), read by each worker. Once started: the API at http://HOST:PORT/robots…, the page at /,
browsable API docs at /docs (Swagger UI) and /redoc (ReDoc), served from the package, no internet needed;
Prometheus metrics at /metrics, added up over the workers (their files in PROMETHEUS_MULTIPROC_DIR if set, else
in a temporary folder). KINSERVE_STORE=s3://bucket/prefix keeps robots in an S3-compatible object store
that several replicas share (KINSERVE_S3_ENDPOINT_URL and the AWS_* variables say where and as whom).

examples:
  kinserve                                    # 127.0.0.1:8000, robots kept in ./data
  kinserve --port 8001 --workers 2 --data-dir /var/lib/kinserve
  KINSERVE_API_TOKEN=s3cret kinserve --host 0.0.0.0
"""


def parser() -> argparse.ArgumentParser:
    """The command line; each flag's default is its KINSERVE_* variable's value, or the built-in default."""
    settings = get_settings()
    cli = argparse.ArgumentParser(
        prog="kinserve",
        description="Serve robot kinematics over HTTP/JSON: forward kinematics, Jacobians, twists, wrenches, torques "
        "and conditioning of URDF, DH and built-in robots, computed by Pinocchio.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cli.add_argument(
        "--host",
        default=settings.host,
        help="address to listen on; 0.0.0.0 for every interface (default: %(default)s; KINSERVE_HOST sets it)",
    )
    cli.add_argument("--port", type=int, default=settings.port, help="TCP port (default: %(default)s; KINSERVE_PORT sets it)")
    cli.add_argument(
        "--workers",
        type=int,
        default=settings.workers,
        help="worker processes; they share the data directory, so a robot loaded through one is known to all "
        "(default: %(default)s; KINSERVE_WORKERS sets it)",
    )
    cli.add_argument(
        "--data-dir",
        default=str(settings.data_dir),
        metavar="DIR",
        help="folder where loaded robots are kept, one JSON file each; created if missing, kept across restarts "
        "(default: %(default)s; KINSERVE_DATA_DIR sets it)",
    )
    cli.add_argument(
        "--log-level",
        default=settings.log_level,
        type=str.lower,
        choices=["critical", "error", "warning", "info", "debug", "trace"],
        help="server log level; info and below also log each request (default: %(default)s; KINSERVE_LOG_LEVEL sets it)",
    )
    return cli


def main(argv: list[str] | None = None) -> None:
    settings = get_settings()
    args = parser().parse_args(argv)
    # Worker processes read their settings from the environment.
    os.environ["KINSERVE_DATA_DIR"] = os.path.abspath(args.data_dir)
    os.environ["KINSERVE_LOG_LEVEL"] = args.log_level
    raise_nofile_limit()  # inherited by worker processes; the connection cap stays at most half of it
    # several workers count in files of one folder, so that /metrics adds them up (app/metrics.py): chosen and
    # emptied before any process that counts starts (the forkserver below imports the metrics too)
    with metrics_dir(args.workers):
        if args.workers == 1 and (settings.body_parsers or settings.ik_processes):
            start_forkserver()  # its imports run beside the server's own, so startup waits less for the parse workers
        serve(args, settings)


def serve(args: argparse.Namespace, settings: Settings) -> None:
    """Run uvicorn with the flags' and the settings' values until it stops."""
    uvicorn.run(
        "app.main:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_level=args.log_level,
        access_log=False,  # kinserve.access logs each request instead, with its X-Request-ID (app/api/edge/observe.py)
        log_config=log_config(settings.log_format, args.log_level),
        timeout_graceful_shutdown=5,
        http=PROTOCOL_PATH,  # httptools + head size limit, head/body deadlines, connection cap (app/server.py)
        timeout_keep_alive=settings.keepalive_timeout,
        # streams (GET /robots/{id}/stream): a message up to 64 KiB past the message limit is read and answered 413,
        # a bigger one closes the stream (1009); one message queued beside the one being read (uvicorn's default is
        # 32: 32 × the limit per stream); no per-message compression (CPU on every message of a 1 kHz loop)
        ws=WS_PROTOCOL_PATH,
        ws_max_size=settings.stream_message_limit + MESSAGE_SLACK,
        ws_max_queue=1,
        ws_per_message_deflate=False,
        # asyncio's loop, not uvloop: libuv accepts one connection per loop turn, so under load new connections
        # waited seconds behind attackers' (a fresh /health p99 of 4.9 s under bench/load.py --attack, 0.38 s
        # with asyncio, which accepts every waiting connection each turn), and bench/bench.py measured no loss;
        # its accepted connections set up in the turn that accepted them (app.eager)
        loop="app.eager:serving_loop",
    )


if __name__ == "__main__":
    main()
