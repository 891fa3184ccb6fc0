"""The stream on a real server (uvicorn, the guarded protocols): a real socket, and the client's robot.stream()."""

from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

import kinserve.stream
from kinserve import Client, InvalidInput, NotFound, StreamClosed

from .api.test_stream import BODIES
from .live import live_server

Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
ENV = {"KINSERVE_BODY_TIMEOUT": "1", "KINSERVE_HEADER_TIMEOUT": "1", "KINSERVE_STREAM_IDLE_SECONDS": "2.5", "KINSERVE_MAX_BODY_BYTES": "4096"}


@pytest.fixture(scope="module")
def server_url(tmp_path_factory: pytest.TempPathFactory) -> str:
    data: Path = tmp_path_factory.mktemp("data")
    with live_server(data, env=ENV) as server:  # a free port (in KINSERVE_TEST_PORTS when set)
        yield server.url


def test_a_real_socket_answers_as_the_post_route_and_outlives_the_http_deadlines(server_url: str) -> None:
    ws_url = server_url.replace("http", "ws") + "/robots/ur5/stream"
    with connect(ws_url) as ws:
        ws.send(json.dumps({"op": "jacobian", "q": Q}))
        assert ws.recv() == httpx.post(f"{server_url}/robots/ur5/jacobian", json={"q": Q}).text
        time.sleep(1.6)  # past KINSERVE_BODY_TIMEOUT and KINSERVE_HEADER_TIMEOUT: a stream is not a request
        ws.send(json.dumps({"op": "fk", "q": Q[:3]}))
        assert json.loads(ws.recv())["status"] == 422
        ws.send(json.dumps({"op": "fk", "qs": [Q] * 200}))  # 9 kB: over the 4 kB body limit, read and refused
        assert json.loads(ws.recv())["status"] == 413
        for _ in range(20):  # pipelined
            ws.send(json.dumps({"op": "fk", "q": Q}))
        assert all("poses" in json.loads(ws.recv()) for _ in range(20))
        # past the body limit and the 1 MiB the server still reads: closed with 1009. The server closes while the
        # client may still be writing, so its unread bytes can reset the connection before the close frame is read
        # (then the send itself fails): either way the stream ends, and a close frame read says 1009.
        with pytest.raises(ConnectionClosed) as closed:
            ws.send(b"x" * (4096 + (2 << 20)))
            ws.recv()
        assert closed.value.rcvd is None or closed.value.rcvd.code == 1009


def test_a_real_socket_answers_every_op_as_its_post_route_text_and_binary(server_url: str) -> None:
    """Each message sent with nothing unanswered: each taken by the stream as the server reads it (app/server.py)."""
    with connect(server_url.replace("http", "ws") + "/robots/ur5/stream") as ws:
        for op, bodies in BODIES.items():
            for body in bodies:
                post = httpx.post(f"{server_url}/robots/ur5/{op}", json=body)
                assert post.status_code == 200, (op, post.text)
                ws.send(json.dumps({"op": op, **body}))
                assert ws.recv() == post.text, (op, body)
                ws.send(json.dumps({"op": op, **body}).encode())
                assert ws.recv() == post.content, (op, body)  # answered in kind


def test_a_real_socket_keeps_the_order_behind_work_in_the_compute_pool(server_url: str) -> None:
    batch = {"qs": [[0.0] * 6] * 100, "frames": "all"}  # ~10 ms of work by its estimate: computed in the pool
    singles = [{"q": [0.01 * k, -1.0, 1.0, 0.2, 0.3, 0.0]} for k in range(5)]
    with connect(server_url.replace("http", "ws") + "/robots/ur5/stream", max_size=None) as ws:
        for body in [batch, *singles]:  # sent without waiting: the singles come while the batch is unanswered
            ws.send(json.dumps({"op": "fk", **body}))
        answers = [ws.recv() for _ in range(6)]
    assert answers == [httpx.post(f"{server_url}/robots/ur5/fk", json=body).text for body in [batch, *singles]]


def test_a_real_socket_is_refused_with_an_http_answer(server_url: str) -> None:
    with pytest.raises(InvalidStatus) as refused:
        connect(server_url.replace("http", "ws") + "/robots/nope/stream")
    assert refused.value.response.status_code == 404
    assert "unknown robot 'nope'" in json.loads(refused.value.response.body)["detail"]


def test_the_clients_stream_gives_what_its_http_methods_give(server_url: str) -> None:
    with Client(server_url) as client:
        ur5 = client.robot("ur5")
        qs = np.array([Q, [0.0, -0.5, 0.7, 0.1, -0.2, 0.4]])
        with ur5.stream() as s:
            np.testing.assert_array_equal(s.jacob0(Q), ur5.jacob0(Q))
            np.testing.assert_array_equal(s.jacob0(qs), ur5.jacob0(qs))
            np.testing.assert_array_equal(s.fkine(Q), ur5.fkine(Q))
            np.testing.assert_array_equal(s.gravload(Q), ur5.gravload(Q))
            solved = s.ik(ur5.fkine(Q))
            assert solved["success"]
            with pytest.raises(InvalidInput) as bad:
                s.jacob0(Q[:5])
            assert "q has 5 values" in str(bad.value)
            assert s.dof == 6 if s.describe() else False  # describe goes over HTTP
            assert s.call("fk", q=Q)["poses"]["tool0"]["translation"] == ur5.compute("fk", Q)["poses"]["tool0"]["translation"].tolist()
        with pytest.raises(NotFound), client.robot("nope").stream():
            pass


def test_the_clients_stream_goes_through_websockets_own_client_where_a_proxy_applies(
    server_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Its own socket (kinserve/stream.py) knows no proxies: where the environment names one, websockets' client."""
    monkeypatch.setattr(kinserve.stream, "_proxied", lambda url: True)
    with Client(server_url) as client, client.robot("ur5").stream() as s:
        assert type(s.client.socket).__name__ == "ClientConnection"
        np.testing.assert_array_equal(s.jacob0(Q), client.robot("ur5").jacob0(Q))
        with pytest.raises(InvalidInput):
            s.jacob0(Q[:5])


def test_the_clients_stream_raises_when_the_service_closes_an_idle_stream(server_url: str) -> None:
    with Client(server_url) as client, client.robot("ur5").stream() as s:
        s.jacob0(Q)
        time.sleep(3.5)  # KINSERVE_STREAM_IDLE_SECONDS is 2.5
        with pytest.raises(StreamClosed) as closed:
            s.jacob0(Q)
        assert closed.value.status == 4408
