"""Logging: every record carries the request's id; ``KINSERVE_LOG_FORMAT=json`` writes one JSON object per line.

The id is the client's ``X-Request-ID`` when it is safe to log (at most 128
characters of ``A-Z a-z 0-9 . _ : = + / -``), else a fresh one; it is set by
:mod:`app.api.edge.observe` for the request's task and the threads it runs in.
"""

from __future__ import annotations

import logging
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Any

import orjson

REQUEST_ID: ContextVar[str | None] = ContextVar("kinserve_request_id", default=None)
FIELDS = ("method", "path", "route", "status", "duration_ms", "client")  # extras the access line carries


class RequestIdFilter(logging.Filter):
    """Adds ``request_id`` (None outside a request) to every record."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.request_id = REQUEST_ID.get()
        return True


class JsonFormatter(logging.Formatter):
    """``{"time", "level", "logger", "message", "request_id", …}``: the access line adds method, path, route, status,
    duration_ms; an exception adds its traceback as ``exception``."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
            "request_id": getattr(record, "request_id", REQUEST_ID.get()),
        }
        for key in FIELDS:
            if hasattr(record, key):
                out[key] = getattr(record, key)
        if record.exc_info:
            out["exception"] = self.formatException(record.exc_info)
        return orjson.dumps(out, default=str).decode()


def log_config(log_format: str, level: str) -> dict[str, Any]:
    """The ``logging.config.dictConfig`` of the server (uvicorn applies it in each worker)."""
    text = "%(asctime)s %(levelname)s %(name)s [%(request_id)s] %(message)s"
    formatter = {"()": f"{__name__}.JsonFormatter"} if log_format == "json" else {"format": text}
    handler = {"class": "logging.StreamHandler", "formatter": "main", "filters": ["request_id"], "stream": "ext://sys.stderr"}
    loggers = {name: {"handlers": ["main"], "level": level.upper(), "propagate": False} for name in ("uvicorn", "kinserve")}
    loggers["uvicorn.error"] = {"level": level.upper()}
    loggers["uvicorn.access"] = {"handlers": [], "propagate": False}  # kinserve.access logs each request instead
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "filters": {"request_id": {"()": f"{__name__}.RequestIdFilter"}},
        "formatters": {"main": formatter},
        "handlers": {"main": handler},
        "loggers": loggers,
    }
