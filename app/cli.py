"""`kinserve`: start the HTTP server (settings from flags or KINSERVE_* variables)."""

from __future__ import annotations

import argparse
import os

import uvicorn

from .config import get_settings
from .server import PROTOCOL_PATH, raise_nofile_limit


def main(argv: list[str] | None = None) -> None:
    settings = get_settings()
    parser = argparse.ArgumentParser(prog="kinserve", description="Pinocchio-backed robot kinematics service")
    parser.add_argument("--host", default=settings.host)
    parser.add_argument("--port", type=int, default=settings.port)
    parser.add_argument("--workers", type=int, default=settings.workers)
    parser.add_argument("--data-dir", default=str(settings.data_dir))
    parser.add_argument("--log-level", default=settings.log_level)
    args = parser.parse_args(argv)
    # Worker processes read their settings from the environment.
    os.environ["KINSERVE_DATA_DIR"] = os.path.abspath(args.data_dir)
    os.environ["KINSERVE_LOG_LEVEL"] = args.log_level
    raise_nofile_limit()  # inherited by worker processes; the connection cap stays at most half of it
    uvicorn.run(
        "app.main:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_level=args.log_level,
        access_log=args.log_level.lower() in ("debug", "info", "trace"),  # formatted per request even when dropped
        timeout_graceful_shutdown=5,
        http=PROTOCOL_PATH,  # httptools + head size limit, head/body deadlines, connection cap (app/server.py)
        timeout_keep_alive=settings.keepalive_timeout,
    )


if __name__ == "__main__":
    main()
