"""Big JSON compute bodies parsed in worker processes, so that no parse holds the server's GIL.

orjson and pydantic hold the GIL for a whole call (≈ 0.15 s for the 12 MB of 10 000 configurations of 64
joints): in a thread, such a parse still stops the event loop, and ``/health``, for that long. A JSON body over
``KINSERVE_INLINE_BODY_BYTES`` is parsed, checked at the door (:func:`app.api.requests.bodies.door`) and validated in
one of ``KINSERVE_BODY_PARSERS`` worker processes (:class:`app.api.scheduling.workers.WorkerProcesses`), which answers the
validated body without its joint values and those values as one (B, dof) array: taking them back costs the
server a copy. Errors (413, 422) come back as they were raised, a 422's inputs as their text (:mod:`app.api.requests.echo`). The pool starts with the app (startup
waits for it, up to 30 s: ``app.main.PARSERS_START_SECONDS``); until it is ready, or once it has failed, a big body is parsed
in a thread instead, one at a time (:func:`app.api.scheduling.offload.read_body`).
"""

from __future__ import annotations

import asyncio
import threading
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel

from ...config import Settings
from ...kinematics.robot import Robot
from ..scheduling.workers import WorkerProcesses
from .bodies import Configurations, Joints, from_json, read_json
from .echo import echoed

M = TypeVar("M", bound=BaseModel)


class ParseProcesses(WorkerProcesses):
    """The pool of parse workers; :meth:`shared` gives every app of a server process the same one."""

    what = "body parse processes"

    @classmethod
    def shared(cls, processes: int) -> ParseProcesses:
        with _SHARED_LOCK:
            found = _SHARED.get(processes)
            if found is None:
                found = _SHARED[processes] = cls(processes)
            return found

    async def parse(self, raw: bytes, model: type[M], settings: Settings, robot: Robot) -> tuple[M, Configurations] | None:
        """The validated body and its configurations, parsed in a worker; None while the pool is not ready (then
        parse it here). A 413 or 422 of the body is raised as in the server."""
        pool = self._started()
        if pool is None:
            return None
        try:
            future = pool.submit(parse_compute_body, raw, model, settings, Joints.of(robot))
            return await asyncio.wrap_future(future)
        except (BrokenProcessPool, RuntimeError) as exc:  # a worker died, or the pool was shut down meanwhile
            self._lost(pool, exc)
            return None


_SHARED: dict[int, ParseProcesses] = {}
_SHARED_LOCK = threading.Lock()


# ----------------------------------------------------------------------------- in the worker processes
def parse_compute_body(raw: bytes, model: type[M], settings: Settings, joints: Joints) -> tuple[M, Configurations]:
    """:func:`app.api.requests.bodies.read_json` and the configurations; the body goes back without `q` and `qs`, whose
    values the (B, dof) array holds (a list of 10⁵ floats would cost the server as long to take back as to parse)."""
    try:
        body = read_json(raw, model, settings)
    except RequestValidationError as exc:
        raise echoed(exc) from None
    configs = from_json(joints, getattr(body, "q", None), getattr(body, "qs", None))
    cleared: dict[str, Any] = {name: None for name in ("q", "qs") if name in type(body).model_fields}
    return body.model_copy(update=cleared), configs
