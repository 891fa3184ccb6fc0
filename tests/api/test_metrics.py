"""Operability: Prometheus metrics at /metrics (a scrape of bounded size), X-Request-ID, logs one line a request
(structured JSON, or text that a client's path cannot break)."""

from __future__ import annotations

import io
import json
import logging
import os
import re
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from prometheus_client.multiprocess import MultiProcessCollector
from prometheus_client.parser import text_string_to_metric_families

from app.config import Settings
from app.logs import REQUEST_ID, JsonFormatter, RequestIdFilter, ServiceHandler, access_handler, log_config
from app.main import create_app

from ..live import live_server

FK = "/robots/{robot_id}/fk"


Samples = dict[tuple[str, tuple[tuple[str, str], ...]], float]


def samples(c: TestClient | httpx.Client) -> Samples:
    r = c.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain"), r.text
    return parsed(r.text)


def parsed(text: str) -> Samples:
    return {(s.name, tuple(sorted(s.labels.items()))): s.value for family in text_string_to_metric_families(text) for s in family.samples}


def value(c: TestClient, name: str, **labels: str) -> float:
    return samples(c).get((name, tuple(sorted(labels.items()))), 0.0)


def test_requests_latency_and_configurations_are_counted_by_route_template(client: TestClient) -> None:
    before = samples(client)
    r = client.post("/robots/ur5/fk", json={"qs": [[0.0] * 6] * 3})
    assert r.status_code == 200
    assert client.post("/robots/puma560/jacobian", json={"q": [0.0] * 6}).status_code == 200
    after = samples(client)

    def delta(name: str, **labels: str) -> float:
        key = (name, tuple(sorted(labels.items())))
        return after.get(key, 0.0) - before.get(key, 0.0)

    assert delta("kinserve_http_requests_total", method="POST", route=FK, status="200") == 1
    assert delta("kinserve_configurations_total", route=FK) == 3
    assert delta("kinserve_configurations_total", route="/robots/{robot_id}/jacobian") == 1
    assert delta("kinserve_http_request_duration_seconds_count", method="POST", route=FK) == 1
    assert delta("kinserve_http_request_duration_seconds_bucket", method="POST", route=FK, le="+Inf") == 1
    assert "/robots/ur5/fk" not in client.get("/metrics").text  # templates, never raw paths


def test_unknown_paths_and_methods_share_one_label_so_a_scrape_stays_bounded(client: TestClient) -> None:
    client.get("/nope/0")  # every series this test makes exists once before the baseline (metrics are per process)
    client.request("BREW", "/coffee")
    client.get("/metrics")
    size = len(client.get("/metrics").text.splitlines())
    for k in range(200):
        assert client.get(f"/nope/{k}/x{k}").status_code == 404
        client.request("BREW", f"/coffee{k}")
    text = client.get("/metrics").text
    assert len(text.splitlines()) <= size + 40  # new series for 'other' methods and statuses only, not one per path
    assert "/nope/" not in text and "coffee" not in text and "BREW" not in text
    assert value(client, "kinserve_http_requests_total", method="GET", route="<unmatched>", status="404") >= 200
    heads = value(client, "kinserve_http_requests_total", method="HEAD", route="/health", status="200")
    assert client.head("/health").status_code == 200
    assert value(client, "kinserve_http_requests_total", method="HEAD", route="/health", status="200") == heads + 1


METHODS = ("GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "BREW")


def concrete(template: str) -> str:
    return re.sub(r"\{path(:path)?\}", "a", template.replace("{robot_id}", "ur5"))


def test_methods_a_route_does_not_serve_do_not_multiply_the_scrape(client: TestClient) -> None:
    """app.metrics: "Label values come from small fixed sets, so a scrape stays a few kilobytes however many robots
    or paths clients try". A 405 counted under the route it partially matched, with the method sent, would add a
    request series and a 17-line latency histogram per (route, method): after one request of each of 8 methods to
    each route a scrape grew from 62 kB to 406 kB (3.7k lines), ~110 ms of event-loop time per scrape (/metrics is
    an ``async def``, open without PROTECT_COMPUTE). Methods a route does not serve share one label (``other``) or
    the ``<unmatched>`` route."""
    spec = client.get("/openapi.json").json()["paths"]
    served = {t: {m.upper() for m in ops} | ({"HEAD"} if "get" in ops else set()) for t, ops in spec.items()}
    for template in spec:
        for method in METHODS:
            client.request(method, concrete(template))
    text = client.get("/metrics").text
    stray = set()
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == "kinserve_http_request_duration_seconds_count" and sample.labels["route"] in served:
                method, route = sample.labels["method"], sample.labels["route"]
                if method not in served[route] | {"other"}:
                    stray.add((method, route))
    assert not stray, f"{len(stray)} latency histograms for methods their route does not serve, e.g. {sorted(stray)[:4]}"


def test_model_cache_hits_and_misses_are_counted(client: TestClient) -> None:
    robot_id = client.post("/robots", json={"dh": {"name": "m", "links": [{"a": 0.7, "alpha": 0}]}}).json()["id"]
    hits, misses = (value(client, "kinserve_model_cache_lookups_total", result=r) for r in ("hit", "miss"))
    client.app.state.registry._cache.discard(robot_id)  # type: ignore[attr-defined]  # as if evicted
    for _ in range(3):
        assert client.post(f"/robots/{robot_id}/fk", json={"q": [0.1]}).status_code == 200
    assert value(client, "kinserve_model_cache_lookups_total", result="miss") == misses + 1  # rebuilt once
    assert value(client, "kinserve_model_cache_lookups_total", result="hit") >= hits + 2
    assert value(client, "kinserve_model_cache_entries") >= 1 and value(client, "kinserve_model_cache_bytes") > 0


def test_store_errors_are_counted(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with TestClient(create_app(Settings(data_dir=tmp_path / "file" / "data"))) as c:
        before = value(c, "kinserve_store_errors_total", backend="dir", error="unavailable")
        assert c.get("/robots").status_code == 503
        assert value(c, "kinserve_store_errors_total", backend="dir", error="unavailable") == before + 1


def test_metrics_need_the_token_only_where_compute_does(tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path, api_token="s3cret"))) as c:  # type: ignore[arg-type]
        assert c.get("/metrics").status_code == 200
    with TestClient(create_app(Settings(data_dir=tmp_path, api_token="s3cret", protect_compute=True))) as c:  # type: ignore[arg-type]
        assert c.get("/metrics").status_code == 401
        assert c.get("/metrics", headers={"Authorization": "Bearer s3cret"}).status_code == 200
    assert "/metrics" not in TestClient(create_app(Settings(data_dir=tmp_path))).get("/openapi.json").json()["paths"]


@pytest.mark.parametrize(
    ("sent", "echoed"),
    [("abc-123_X.y:z", True), ("0f8fad5b-d9cb-469f-a165-70867728950e", True), ("has space", False), ("x" * 129, False), ("ü", False)],
)
def test_a_safe_request_id_is_echoed_and_any_other_replaced(client: TestClient, sent: str, echoed: bool) -> None:
    r = client.get("/health", headers={"X-Request-ID": sent.encode("utf-8")})  # type: ignore[dict-item]
    rid = r.headers["x-request-id"]
    assert (rid == sent) is echoed
    if not echoed:
        assert re.fullmatch(r"[0-9a-f]{32}", rid), rid


def test_a_request_id_ending_in_a_newline_is_replaced_not_echoed(client: TestClient) -> None:
    """Python's ``$`` also matches before a final newline, so ``re.match`` of ``^[…]{1,128}$`` counts ``abc\\n`` as
    safe: echoed, it would put a line feed in a response header (RFC 9110 forbids it; uvicorn's parser refuses
    such a header, but an ASGI server that passes it on, or a TestClient, does not) and in the logs."""
    r = client.get("/health", headers={"X-Request-ID": "abc\n"})
    rid = r.headers["x-request-id"]
    assert "\n" not in rid and re.fullmatch(r"[0-9a-f]{32}", rid), repr(rid)


def test_each_request_gets_an_id_that_is_returned_and_logged(client: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="kinserve.access")
    ids = {client.get("/robots/ur5").headers["x-request-id"] for _ in range(3)}
    assert len(ids) == 3 and all(re.fullmatch(r"[0-9a-f]{32}", i) for i in ids)
    logged = [rec for rec in caplog.records if rec.name == "kinserve.access"]
    assert {getattr(rec, "route", None) for rec in logged} == {"/robots/{robot_id}"}
    assert all(getattr(rec, "status", None) == 200 for rec in logged)
    token = REQUEST_ID.set("req-1")
    try:
        rec = logging.LogRecord("kinserve.store", logging.WARNING, __file__, 1, "store %s", ("down",), None)
        RequestIdFilter().filter(rec)
    finally:
        REQUEST_ID.reset(token)
    assert rec.request_id == "req-1"  # type: ignore[attr-defined]


def test_json_logs_are_one_object_per_line_with_the_request_fields() -> None:
    rec = logging.LogRecord("kinserve.access", logging.INFO, __file__, 1, "%s %s %d", ("GET", "/health", 200), None)
    rec.request_id, rec.route, rec.status, rec.duration_ms = "abc", "/health", 200, 0.42  # type: ignore[attr-defined]
    line = JsonFormatter().format(rec)
    assert "\n" not in line
    out = json.loads(line)
    assert out["message"] == "GET /health 200" and out["level"] == "info" and out["logger"] == "kinserve.access"
    assert out["request_id"] == "abc" and out["route"] == "/health" and out["status"] == 200 and out["duration_ms"] == 0.42
    assert log_config("json", "info")["formatters"]["main"] == {"()": "app.logs.JsonFormatter"}


@pytest.mark.parametrize("log_format", ["text", "json"])
def test_the_servers_access_line_is_the_line_its_formatter_writes(log_format: str) -> None:
    """The server's handler writes access lines without a LogRecord (app.logs.ServiceHandler.access): each is the
    line logging writes for the same record, at the same time, in either format; any other handler in place
    (a configuration of one's own, pytest's) gets the record through logging instead."""
    config = log_config(log_format, "info")
    formatter = JsonFormatter() if log_format == "json" else logging.Formatter(config["formatters"]["main"]["format"])
    fast, slow = io.StringIO(), io.StringIO()
    handler = ServiceHandler(fast)
    handler.setFormatter(formatter)
    handler.addFilter(RequestIdFilter())
    reference = logging.StreamHandler(slow)
    reference.setFormatter(formatter)
    fields = {"method": "POST", "path": "/robots/ur5/jacobian", "route": "/robots/{robot_id}/jacobian", "status": 200, "duration_ms": 0.412}
    for created in (1766651234.0, 1766651234.0999, 1766651234.9996, 1766690000.5):
        handler.access(created, "trace-42", "POST /robots/ur5/jacobian 200 0.4 ms", fields)
        rec = logging.makeLogRecord({"name": "kinserve.access", "levelno": logging.INFO, "levelname": "INFO", "msg": "%s",
                                     "args": ("POST /robots/ur5/jacobian 200 0.4 ms",), "request_id": "trace-42", **fields})
        rec.created, rec.msecs = created, int((created - int(created)) * 1000) + 0.0
        reference.handle(rec)
    assert fast.getvalue() == slow.getvalue() and fast.getvalue().count("\n") == 4
    parent = logging.getLogger("kinserve")
    saved = parent.handlers[:], parent.propagate, parent.level
    try:
        parent.handlers, parent.propagate = [handler], False
        parent.setLevel(logging.INFO)
        assert access_handler() is handler
        parent.setLevel(logging.WARNING)
        assert access_handler() is None  # INFO off: no line at all
        parent.setLevel(logging.INFO)
        parent.handlers = [handler, reference]
        assert access_handler() is None
    finally:
        parent.handlers, parent.propagate = saved[0], saved[1]
        parent.setLevel(saved[2])


def test_a_server_with_json_logs_writes_each_request_as_json_with_its_id(tmp_path: Path) -> None:
    with live_server(tmp_path, env={"KINSERVE_LOG_FORMAT": "json", "KINSERVE_LOG_LEVEL": "info"}) as server:
        r = httpx.post(f"{server.url}/robots/ur5/fk", json={"q": [0] * 6}, headers={"X-Request-ID": "trace-42"}, timeout=30)
        assert r.status_code == 200 and r.headers["x-request-id"] == "trace-42"
        deadline = time.monotonic() + 10
        while "trace-42" not in server.stderr.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        lines = [json.loads(line) for line in server.stderr.read_text().splitlines() if line.startswith("{")]
    [access] = [line for line in lines if line.get("request_id") == "trace-42"]
    assert access["logger"] == "kinserve.access" and access["route"] == FK and access["status"] == 200
    assert access["path"] == "/robots/ur5/fk" and access["duration_ms"] > 0
    assert any(line["logger"].startswith("uvicorn") for line in lines)  # the server's own lines are JSON too


def test_a_newline_in_the_path_cannot_forge_a_text_access_log_line(tmp_path: Path) -> None:
    """The text access line writes the decoded path: written as is, ``%0A`` in a URL would start a new log line
    with whatever the client wrote, here a forged ``DELETE /robots/ur5 204`` under a request id of the client's
    choosing. Each request stays one line, its control characters escaped."""
    forged = "2026-12-14 21:00:00,000 INFO kinserve.access [forged] DELETE /robots/ur5 204 1.0 ms"
    with live_server(tmp_path, env={"KINSERVE_LOG_LEVEL": "info"}) as server:
        r = httpx.get(f"{server.url}/nope%0A{forged.replace(' ', '%20')}", timeout=30)
        assert r.status_code == 404
        time.sleep(0.3)
        log = server.stderr.read_text(errors="replace")
    lines = log.splitlines()
    assert not any(line.startswith(forged) for line in lines), log[-800:]
    assert any(line.startswith(tuple("0123456789")) and "GET /nope\\n2026-12-14 21:00:00" in line for line in lines), log[-800:]  # one line, escaped


def scrape(url: str) -> Samples:
    """/metrics over a new connection, which either worker may accept."""
    with httpx.Client(base_url=url, timeout=30) as http:
        return samples(http)


def pids(found: Samples) -> set[str]:
    return {dict(labels)["pid"] for name, labels in found if name == "process_resident_memory_bytes"}


def test_two_workers_add_up_on_every_scrape_and_a_worker_killed_keeps_its_counts(tmp_path: Path) -> None:
    """kinserve --workers 2: whichever worker a scrape reaches, it answers the sum of both workers' counts; the
    process metrics are each worker's (label pid). A worker killed and replaced: its counts stay in the sums, its
    live gauges (its model cache) leave them. A server started again on the folder starts counting from zero."""
    folder = tmp_path / "metrics"
    env = {"PROMETHEUS_MULTIPROC_DIR": str(folder)}
    fk = ("kinserve_http_requests_total", (("method", "POST"), ("route", FK), ("status", "200")))

    def per_worker() -> list[float]:
        """The FK requests each process's own file counts."""
        counts = []
        for file in sorted(folder.glob("counter_*.db")):
            found = {(s.name, tuple(sorted(s.labels.items()))): s.value for m in MultiProcessCollector.merge([str(file)]) for s in m.samples}
            counts.append(found.get(fk, 0.0))
        return counts

    with live_server(tmp_path / "data", workers=2, env=env) as server:
        def one(_: int) -> int:  # a new connection each: the two workers accept them in turn or at random
            return httpx.post(f"{server.url}/robots/ur5/fk", json={"qs": [[0.0] * 6] * 2}, timeout=30).status_code

        sent = 0
        with ThreadPoolExecutor(8) as pool:
            while sum(c > 0 for c in per_worker()) < 2 and sent < 400:
                assert set(pool.map(one, range(40))) == {200}
                sent += 40
        assert sum(c > 0 for c in per_worker()) == 2 and sum(per_worker()) == sent
        for _ in range(10):
            found = scrape(server.url)
            assert found[fk] == sent
            assert found[("kinserve_configurations_total", (("route", FK),))] == 2 * sent
            assert found[("kinserve_http_request_duration_seconds_count", (("method", "POST"), ("route", FK)))] == sent
            assert found[("kinserve_model_cache_entries", ())] == 2  # each worker built the UR5 once
            assert len(pids(found)) == 2
        workers = {int(p) for p in pids(found)}
        killed = min(workers)
        assert Path(f"/proc/{killed}/status").read_text().count(f"PPid:\t{server.pid}\n") == 1  # a worker of this server
        os.kill(killed, signal.SIGKILL)
        deadline = time.monotonic() + 90
        while (str(killed) in pids(found) or len(pids(found)) < 2) and time.monotonic() < deadline:
            time.sleep(0.5)
            found = scrape(server.url)
        assert str(killed) not in pids(found) and len(pids(found)) == 2, pids(found)
        assert found[fk] == sent  # the killed worker's counts stay
        assert found[("kinserve_model_cache_entries", ())] == 1  # its cache is gone; the new worker has built none
    with live_server(tmp_path / "data", workers=2, env=env) as server:
        assert fk not in scrape(server.url)
        assert one(0) == 200
        assert all(scrape(server.url)[fk] == 1 for _ in range(4))
