"""Logging: every record carries the request's id; ``KINSERVE_LOG_FORMAT=json`` writes one JSON object per line.

The id is the client's ``X-Request-ID`` when it is safe to log (at most 128
characters of ``A-Z a-z 0-9 . _ : = + / -``), else a fresh one; it is set by
:mod:`app.api.edge.observe` for the request's task and the threads it runs in.
"""

from __future__ import annotations

import logging
import time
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


TEXT = "%(asctime)s %(levelname)s %(name)s [%(request_id)s] %(message)s"


class ServiceHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """The server's handler (stderr). :meth:`access` writes an access line without the logging machinery (a
    LogRecord, the caller's frame, the filters: ~11 µs a line against ~2 µs), the very line its formatter writes
    for the same record (tests/test_logs.py)."""

    def access(self, created: float, request_id: str, message: str, fields: dict[str, Any]) -> None:
        """The access line ``message`` of request ``request_id`` at ``created`` (s since the epoch), with the JSON
        format's ``fields``."""
        formatter = self.formatter
        if isinstance(formatter, JsonFormatter):
            out = {
                "time": datetime.fromtimestamp(created, UTC).isoformat(timespec="milliseconds"),
                "level": "info",
                "logger": ACCESS,
                "message": message,
                "request_id": request_id,
                **fields,
            }
            line = orjson.dumps(out, default=str).decode()
        else:
            msecs = int((created - int(created)) * 1000)  # as LogRecord and Formatter.formatTime compute it
            stamp = time.strftime(logging.Formatter.default_time_format, time.localtime(created))
            line = f"{stamp},{msecs:03d} INFO {ACCESS} [{request_id}] {message}"
        try:
            with self.lock:  # type: ignore[union-attr]
                self.stream.write(line + self.terminator)
                self.flush()
        except Exception:  # as Handler.emit: a failed write says so on stderr, the request goes on
            self.handleError(logging.makeLogRecord({"msg": line}))


ACCESS = "kinserve.access"


def access_handler() -> ServiceHandler | None:
    """The handler the access lines go to when the server's own logging configuration (:func:`log_config`) is the
    one in place and lets INFO through, so :meth:`ServiceHandler.access` writes exactly what logging would; else
    None (tests' handlers, a configuration of one's own: the access line goes through ``logging``)."""
    logger = logging.getLogger(ACCESS)
    parent = logger.parent
    if logger.handlers or logger.filters or not logger.propagate or parent is None or parent.name != "kinserve":
        return None
    handlers = parent.handlers
    if len(handlers) != 1 or parent.filters or parent.propagate:
        return None
    handler = handlers[0]
    if type(handler) is not ServiceHandler or handler.level > logging.INFO or not logger.isEnabledFor(logging.INFO):
        return None
    if [type(f) for f in handler.filters] != [RequestIdFilter]:
        return None
    formatter = handler.formatter
    if not isinstance(formatter, JsonFormatter) and (formatter is None or formatter._fmt != TEXT or formatter.datefmt):
        return None
    return handler


def log_config(log_format: str, level: str) -> dict[str, Any]:
    """The ``logging.config.dictConfig`` of the server (uvicorn applies it in each worker)."""
    formatter = {"()": f"{__name__}.JsonFormatter"} if log_format == "json" else {"format": TEXT}
    handler = {"class": f"{__name__}.ServiceHandler", "formatter": "main", "filters": ["request_id"], "stream": "ext://sys.stderr"}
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
