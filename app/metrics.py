"""Prometheus metrics, served at ``/metrics`` in the text exposition format.

Label values come from small fixed sets, so a scrape stays a few kilobytes
however many robots or paths clients try: the ``route`` label is the route
template (``/robots/{robot_id}/fk``), never the raw path; a path no route
matches counts under ``<unmatched>`` and the page's static files under
``/static``. Counters are per process: with ``KINSERVE_WORKERS`` > 1 a scrape
sees the worker that answered it, so where metrics matter (Kubernetes) run one
worker per pod and let the replicas be the processes.
"""

from __future__ import annotations

from collections.abc import Callable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, ProcessCollector, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

__all__ = ["CONTENT_TYPE_LATEST", "REGISTRY", "UNMATCHED", "exposition", "watch_cache"]

REGISTRY = CollectorRegistry(auto_describe=True)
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
STREAMS_OPEN = Gauge("kinserve_streams_open", "WebSocket streams open (GET /robots/{id}/stream)", registry=REGISTRY)
STREAMS_IN_FLIGHT = Gauge(
    "kinserve_stream_messages_in_flight", "Stream messages received and not yet answered (at most 8 a stream)", registry=REGISTRY
)
STREAM_MESSAGES = Counter(
    "kinserve_stream_messages", "Stream messages answered, by op and status (the POST route's status)", ["op", "status"], registry=REGISTRY
)
CACHE_BYTES = Gauge("kinserve_model_cache_bytes", "Estimated bytes of the built models cached", registry=REGISTRY)
CACHE_ENTRIES = Gauge("kinserve_model_cache_entries", "Built models cached", registry=REGISTRY)
HITS, MISSES = CACHE.labels("hit"), CACHE.labels("miss")


def watch_cache(info: Callable[[], dict[str, int]]) -> None:
    """Report the model cache of this process's registry (``Registry.cache_info``) at each scrape."""
    CACHE_BYTES.set_function(lambda: info()["bytes"])
    CACHE_ENTRIES.set_function(lambda: info()["entries"])


def exposition() -> bytes:
    """The text every scrape gets: this process's metrics."""
    return generate_latest(REGISTRY)
