"""Prometheus metrics, served at ``/metrics`` in the text exposition format.

Label values come from small fixed sets, so a scrape stays a few kilobytes
however many robots or paths clients try: the ``route`` label is the route
template (``/robots/{robot_id}/fk``), never the raw path; a path no route
matches counts under ``<unmatched>`` and the page's static files under
``/static``.

One worker keeps its metrics in memory. Several (``kinserve --workers N``) count
in prometheus_client's multiprocess mode (the folder of ``PROMETHEUS_MULTIPROC_DIR``,
:mod:`app.multiprocess`), and a scrape of any worker adds up every worker's:

* counters and histograms: summed over every worker since the server started,
  workers that have exited or been replaced included (a count never goes back);
* gauges: summed over the workers alive (``livesum``): streams open, stream
  messages in flight, and the model caches' entries and bytes (each worker has
  its own cache, so a model two workers built counts twice: the bytes are the
  memory the caches hold). A worker writes its cache's figures whenever its cache
  changes, since a callback gauge is read only by the process scraped;
* the process metrics (CPU seconds, resident memory, descriptors, start time) are
  those of each worker alive, one series each, labelled ``pid``: they do not add up
  (start times, descriptor limits), and a sum is one PromQL ``sum`` away.
"""

from __future__ import annotations

import functools
import os
import re
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, ProcessCollector, generate_latest, values
from prometheus_client.exposition import CONTENT_TYPE_LATEST
from prometheus_client.metrics_core import Metric
from prometheus_client.multiprocess import MultiProcessCollector, mark_process_dead

from .multiprocess import ENV, worker_mark

__all__ = ["CONTENT_TYPE_LATEST", "MULTIPROCESS", "REGISTRY", "UNMATCHED", "cache_changed", "exposition", "serving", "watch_cache"]

# prometheus_client chose its value class at its import, from PROMETHEUS_MULTIPROC_DIR: follow that choice
MULTIPROCESS: bool = getattr(values.ValueClass, "_multiprocess", False)
REGISTRY = CollectorRegistry(auto_describe=True)
if not MULTIPROCESS:
    ProcessCollector(registry=REGISTRY)  # CPU seconds, resident memory, open descriptors of this process
UNMATCHED = "<unmatched>"

REQUESTS = Counter(
    "kinserve_http_requests", "HTTP requests answered, by method, route template and status", ["method", "route", "status"], registry=REGISTRY
)
LATENCY = Histogram(
    "kinserve_http_request_duration_seconds",
    "Time from the request to the end of its answer, by method and route template",
    ["method", "route"],
    buckets=(0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0),
    registry=REGISTRY,
)
CONFIGURATIONS = Counter(
    "kinserve_configurations", "Configurations (or IK targets) computed, by route template", ["route"], registry=REGISTRY
)
CACHE = Counter("kinserve_model_cache_lookups", "Built-model cache lookups, by result (hit or miss)", ["result"], registry=REGISTRY)
STORE_ERRORS = Counter(
    "kinserve_store_errors",
    "Requests the robot store failed (unavailable: answered 503; storage: answered 507), by backend",
    ["backend", "error"],
    registry=REGISTRY,
)
STORE_SECONDS = Histogram(
    "kinserve_store_call_duration_seconds",
    "Object-store calls (KINSERVE_STORE=s3://…), by operation, failed ones included",
    ["operation"],
    buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
    registry=REGISTRY,
)
STREAMS_OPEN = Gauge(
    "kinserve_streams_open", "WebSocket streams open (GET /robots/{id}/stream)", registry=REGISTRY, multiprocess_mode="livesum"
)
STREAMS_IN_FLIGHT = Gauge(
    "kinserve_stream_messages_in_flight",
    "Stream messages received and not yet answered (at most 8 a stream)",
    registry=REGISTRY,
    multiprocess_mode="livesum",
)
STREAM_MESSAGES = Counter(
    "kinserve_stream_messages", "Stream messages answered, by op and status (the POST route's status)", ["op", "status"], registry=REGISTRY
)
CACHE_BYTES = Gauge("kinserve_model_cache_bytes", "Estimated bytes of the built models cached", registry=REGISTRY, multiprocess_mode="livesum")
CACHE_ENTRIES = Gauge("kinserve_model_cache_entries", "Built models cached", registry=REGISTRY, multiprocess_mode="livesum")
HITS, MISSES = CACHE.labels("hit"), CACHE.labels("miss")
_watched: list[Callable[[], dict[str, int]]] = []  # multiprocess mode: the cache whose figures cache_changed() writes
_writing = threading.Lock()  # so that figures read earlier are never written over later ones


def watch_cache(info: Callable[[], dict[str, int]]) -> None:
    """Report the model cache of this process's registry (``Registry.cache_info``): read at each scrape, or with
    several workers written by :func:`cache_changed` whenever it changes."""
    if MULTIPROCESS:
        _watched[:] = [info]
        cache_changed()
    else:
        CACHE_BYTES.set_function(lambda: info()["bytes"])
        CACHE_ENTRIES.set_function(lambda: info()["entries"])


def cache_changed() -> None:
    """The model cache has taken or dropped a model: with several workers, write its figures for the scrapes."""
    if _watched:
        with _writing:
            info = _watched[0]()
            CACHE_BYTES.set(info["bytes"])
            CACHE_ENTRIES.set(info["entries"])


def _folder() -> Path:
    return Path(os.environ[ENV])


@contextmanager
def serving() -> Iterator[None]:
    """Around a worker's serving (its lifespan): in multiprocess mode, mark it as a worker whose process metrics
    scrapes report, and when it stops take its live gauges (streams, model cache) out of the sums."""
    if not MULTIPROCESS:
        yield
        return
    mark = worker_mark(_folder(), os.getpid())
    mark.touch()
    try:
        yield
    finally:
        mark.unlink(missing_ok=True)
        mark_process_dead(os.getpid())


_PID = re.compile(r"(?:gauge_live\w+_|worker-)(\d+)(?:\.db)?")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # no signal: only whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists, as another user's
    return True


def _live_workers() -> list[int]:
    """The workers alive; a process that died without its lifespan's end (killed) is taken out of the live gauges."""
    folder = _folder()
    workers: list[int] = []
    for name in os.listdir(folder):
        found = _PID.fullmatch(name)
        if found is None:
            continue
        pid = int(found.group(1))
        if not _alive(pid):
            if name.startswith("worker-"):
                (folder / name).unlink(missing_ok=True)
            mark_process_dead(pid, str(folder))
        elif name.startswith("worker-"):
            workers.append(pid)
    return sorted(workers)


class WorkerProcesses:
    """Prometheus' process metrics of each worker alive, labelled ``pid`` (read from ``/proc``)."""

    def __init__(self) -> None:
        self._collectors: dict[int, ProcessCollector] = {}

    def collect(self) -> Iterable[Metric]:
        workers = _live_workers()
        for pid in set(self._collectors) - set(workers):
            del self._collectors[pid]
        families: dict[str, Metric] = {}
        for pid in workers:
            collector = self._collectors.get(pid)
            if collector is None:
                collector = self._collectors[pid] = ProcessCollector(pid=functools.partial(int, pid), registry=None)
            for family in collector.collect():
                merged = families.setdefault(family.name, Metric(family.name, family.documentation, family.type))
                for sample in family.samples:
                    merged.add_sample(sample.name, {**sample.labels, "pid": str(pid)}, sample.value)
        return families.values()


_scrape: list[CollectorRegistry] = []  # multiprocess mode: every worker's files and process metrics, made on first use


def exposition() -> bytes:
    """The text every scrape gets: this process's metrics, or with several workers the sums of theirs."""
    if not MULTIPROCESS:
        return generate_latest(REGISTRY)
    if not _scrape:
        registry = CollectorRegistry()
        # collected in this order: the dead workers' live gauges are taken out before the files are added up
        registry.register(WorkerProcesses())  # type: ignore[arg-type]
        MultiProcessCollector(registry)
        _scrape.append(registry)
    return generate_latest(_scrape[0])
