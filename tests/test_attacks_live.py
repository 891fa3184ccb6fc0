"""The bounded-resources attacks against a real server: each answers its 4xx (or a finite 200), while a
well-behaved client's /health keeps answering within a second and the process stays alive with bounded memory.

One server for the module (started by the test, on 127.0.0.1); each attack is sent a few times while a probe
thread asks /health every 20 ms.
"""

from __future__ import annotations

import http.client
import threading
from collections.abc import Iterator
from pathlib import Path

import orjson
import pytest

from .attacks import CHAIN64, probe_until, request_attacks
from .live import LiveServer, live_server, rss_kib

RSS_BOUND_KIB = 1_500_000  # far below what any of these did before (2–24 GB), far above the idle ~250 MB
EXPECTED = {
    "fk puma560 frames=tool x1e6 (8 MB)": (413, "KINSERVE_MAX_FRAMES"),
    "fk pr2 frames=all x10000 qs": (413, "KINSERVE_MAX_ANSWER_BYTES"),
    "conditioning chain64 x10000 qs": (413, "KINSERVE_MAX_WORK_BYTES"),
    "jacobian ur5 .npy declaring (1e9, 6)": (413, "KINSERVE_MAX_BATCH"),
    "inverse-velocity planar2 dls damping=0 singular": (200, "qdot"),
    "inverse-velocity planar2 dls damping=1e200": (200, "qdot"),
    "urdf 999-joint chain": (413, "KINSERVE_MAX_DOF"),
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, str]]:
    with live_server(Path(tmp_path_factory.mktemp("attacked"))) as srv:
        port = int(srv.url.rsplit(":", 1)[1])
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("POST", "/robots", orjson.dumps(CHAIN64), {"content-type": "application/json"})
        chain64 = orjson.loads(conn.getresponse().read())["id"]
        conn.close()
        yield srv, chain64


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_attack_is_refused_while_health_answers(server: tuple[LiveServer, str], name: str) -> None:
    srv, chain64 = server
    port = int(srv.url.rsplit(":", 1)[1])
    path, body, content_type = request_attacks(chain64)[name]
    status, words = EXPECTED[name]
    stop, times = threading.Event(), []  # type: ignore[var-annotated]
    prober = threading.Thread(target=probe_until, args=(port, stop, times))
    prober.start()
    try:
        for _ in range(3):
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
            conn.request("POST", path, body, {"content-type": content_type})
            response = conn.getresponse()
            text = response.read().decode()
            conn.close()
            assert response.status == status, text[:500]
            assert words in text, text[:500]
            if status == 200:  # finite joint rates (JSON has no NaN; a null would be the encoder's NaN)
                qdot = orjson.loads(text)["qdot"]
                assert all(isinstance(v, float) and abs(v) < 1e300 for v in qdot), qdot
    finally:
        stop.set()
        prober.join()
    assert times and max(times) < 1.0, f"/health took up to {max(times):.2f} s during {name!r}"
    assert rss_kib(srv.pid) < RSS_BOUND_KIB
