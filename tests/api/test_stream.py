"""GET /robots/{id}/stream: each message answered as its POST route answers, errors as messages, the bounds."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse

from app.api.answers.responses import Answer
from app.api.routes.compute import Work
from app.api.routes.stream import IDLE_CLOSE, MAX_IN_FLIGHT, OPS, Op
from app.api.scheduling import cost
from app.config import Settings
from app.main import create_app
from app.server import DIRECT

Q = [0.1, -1.0, 1.0, 0.2, 0.3, 0.0]
QS = [Q, [0.0, -0.5, 0.7, 0.1, -0.2, 0.4], [0.3, -1.2, 1.4, 0.0, 0.6, -0.3]]
TARGET = {"translation": [0.3, 0.2, 0.4], "rpy": [3.1, 0.1, 0.2]}
# one body per op of the contract, single and batch
BODIES: dict[str, list[dict[str, Any]]] = {
    "fk": [{"q": Q}, {"qs": QS, "frames": "all"}],
    "jacobian": [{"q": Q}, {"qs": QS, "qdot": [0.1] * 6, "include_pose": False}],
    "velocity": [{"q": Q, "qdot": [0.1, 0.2, 0.3, 0.0, 0.1, 0.2]}, {"qs": QS, "qdot": [0.1] * 6, "reference": "local"}],
    "inverse-velocity": [{"q": Q, "twist": [0.1, 0, 0, 0, 0, 0.1]}, {"qs": QS, "twist": [0, 0.1, 0, 0, 0, 0], "method": "dls", "damping": 0.05}],
    "torques": [{"q": Q, "wrench": [0, 0, 10, 0, 0, 0], "gravity": True}, {"qs": QS, "wrench": [1, 0, 0, 0, 0, 0]}],
    "conditioning": [{"q": Q}, {"qs": QS, "rows": "translation"}],
    "ik": [{"target": TARGET}, {"targets": [TARGET, {"translation": [0.2, -0.3, 0.5]}], "axes": [True, True, True, False, False, False]}],
    "inverse-dynamics": [{"q": Q, "qdot": [0.1] * 6, "qddot": [0.2] * 6}, {"qs": QS, "payload": {"mass": 2.0}}],
    "mass-matrix": [{"q": Q}, {"qs": QS}],
    "dynamics-terms": [{"q": Q, "qdot": [0.1] * 6}, {"qs": QS}],
    "forward-dynamics": [{"q": Q, "tau": [1.0] * 6}, {"qs": QS, "tau": [0.5] * 6, "qdot": [0.1] * 6}],
    "collisions": [
        {"q": Q, "distance": True},
        {"qs": QS, "obstacles": [{"shape": "box", "size": [2.0, 2.0, 0.05], "pose": {"translation": [0, 0, -0.03]}}], "margin": 0.01},
    ],
}


class DirectServer:
    """The app behind what kinserve's WebSocket protocol offers a stream (the scope's ``app.server.DIRECT``
    extension: app/server.py), played over the test client's ASGI calls: each message is offered to the attached
    handler before the app receives it, and what the handler writes is sent at once. The protocol offers a message
    as it reads it, and the stream takes one only with nothing unanswered, so only while it waits to receive: the
    same order of events."""

    def __init__(self, app: Any) -> None:
        self.app = app
        self.state = app.state
        self.taken = 0  # messages the handler took

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "websocket":
            await self.app(scope, receive, send)
            return
        handler: Any = None
        written: list[dict[str, Any]] = []

        def attach(taker: Any) -> None:
            nonlocal handler
            handler = taker

        def send_now(body: bytes, binary: bool) -> None:
            written.append({"type": "websocket.send", "bytes": body} if binary else {"type": "websocket.send", "text": body.decode()})

        async def offered() -> Any:
            while True:
                message = await receive()
                if handler is None or message["type"] != "websocket.receive":
                    return message
                raw = message.get("text")
                if not handler(raw if raw is not None else message.get("bytes") or b""):
                    return message
                self.taken += 1
                for answer in written:
                    await send(answer)
                written.clear()

        extensions = {**scope.get("extensions", {}), DIRECT: {"attach": attach, "send": send_now}}
        await self.app({**scope, "extensions": extensions}, offered, send)


@pytest.fixture(params=["asgi", "direct"])
def served(request: pytest.FixtureRequest) -> str:
    """Every test twice: each message received through ASGI (any server), and offered first as the server reads it
    (kinserve's, :class:`DirectServer`)."""
    return str(request.param)


def make_client(tmp_path: Path, served: str, **settings: Any) -> TestClient:
    app = create_app(Settings(data_dir=tmp_path / "data", **settings))
    return TestClient(DirectServer(app) if served == "direct" else app)


@pytest.fixture
def client(tmp_path: Path, served: str) -> Iterator[TestClient]:
    with make_client(tmp_path, served) as c:
        yield c


def message(op: str, **body: Any) -> str:
    return json.dumps({"op": op, **body})


def test_every_op_answers_exactly_what_its_post_route_answers_single_and_batch(client: TestClient, served: str) -> None:
    assert set(BODIES) == set(OPS)  # every op is checked, and every op of the contract is served
    with client.websocket_connect("/robots/ur5/stream") as ws:
        for op, bodies in BODIES.items():
            for body in bodies:
                post = client.post(f"/robots/ur5/{op}", json=body)
                assert post.status_code == 200, (op, post.text)
                ws.send_text(message(op, **body))
                assert ws.receive_text() == post.text, (op, body)  # the same bytes
                ws.send_bytes(message(op, **body).encode())
                assert ws.receive_bytes() == post.content, (op, body)  # binary: answered in kind, the same bytes
    if served == "direct":  # each sent with nothing unanswered: each taken as read
        assert client.app.taken == 2 * sum(len(b) for b in BODIES.values())


def test_answers_come_in_the_order_the_messages_were_sent(client: TestClient) -> None:
    with client.websocket_connect("/robots/ur5/stream") as ws:
        for k in range(20):  # sent without waiting
            ws.send_text(message("fk", q=[0.01 * k, -1.0, 1.0, 0.2, 0.3, 0.0]))
        answers = [json.loads(ws.receive_text()) for _ in range(20)]
    for k, answer in enumerate(answers):
        expected = client.post("/robots/ur5/fk", json={"q": [0.01 * k, -1.0, 1.0, 0.2, 0.3, 0.0]}).json()
        assert answer == expected


@pytest.mark.parametrize(
    ("sent", "status", "named"),
    [
        (message("jacobian", q=Q[:5]), 422, "q has 5 values"),
        (message("jacobian", q=Q, frame="nope"), 404, "unknown frame 'nope'"),
        (message("jacobian", q=Q, reference="sideways"), 422, "reference"),
        (message("fk", q=Q, colour="red"), 422, "colour"),
        (message("teleport", q=Q), 422, "op must be one of fk, jacobian"),
        (json.dumps({"q": Q}), 422, "op must be one of"),
        (message("collisions", q=Q, obstacles=[{"shape": "sphere", "size": -1.0}]), 422, "obstacles"),
        ("this is not JSON", 422, "JSON decode error"),
        ("[1, 2, 3]", 422, "a stream message is a JSON object"),
        (message("jacobian", qs=[Q] * 20_000), 413, "KINSERVE_MAX_BATCH"),
    ],
)
def test_an_error_answers_status_and_detail_naming_the_field_and_the_stream_stays_open(
    client: TestClient, sent: str, status: int, named: str
) -> None:
    with client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(sent)
        error = json.loads(ws.receive_text())
        assert set(error) == {"status", "detail"} and error["status"] == status
        assert named in json.dumps(error["detail"])
        ws.send_text(message("jacobian", q=Q))  # still answered
        assert json.loads(ws.receive_text())["frame"] == "tool0"


def test_a_validation_error_is_the_post_routes_422_detail(client: TestClient) -> None:
    body = {"q": Q, "reference": "sideways"}
    post = client.post("/robots/ur5/jacobian", json=body)
    with client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("jacobian", **body))
        assert json.loads(ws.receive_text()) == {"status": 422, "detail": post.json()["detail"]}


def test_a_message_over_the_stream_message_limit_answers_413_naming_it(tmp_path: Path, served: str) -> None:
    """Stream messages have their own limit (1 MiB by default, within the body limit): the read buffers of every
    stream a worker holds are bounded by streams × 2 × that."""
    with make_client(tmp_path, served, max_stream_message_bytes=4096) as client, client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("jacobian", qs=[Q] * 200))
        error = json.loads(ws.receive_text())
        assert error["status"] == 413 and "KINSERVE_MAX_STREAM_MESSAGE_BYTES" in error["detail"] and "POST" in error["detail"]
        ws.send_text(message("jacobian", q=Q))
        assert json.loads(ws.receive_text())["frame"] == "tool0"


def test_a_message_over_the_body_limit_answers_413_and_the_stream_stays_open(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, max_body_bytes=2048) as client, client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("jacobian", qs=[Q] * 100))
        error = json.loads(ws.receive_text())
        assert error["status"] == 413 and "KINSERVE_MAX_BODY_BYTES" in error["detail"]
        ws.send_bytes(message("jacobian", q=Q).encode())  # binary messages are answered in kind
        assert json.loads(ws.receive_bytes())["frame"] == "tool0"


def test_a_big_message_is_read_in_a_thread_and_answers_as_the_post_route(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, inline_body_bytes=1024, body_parsers=0) as client:
        body = {"qs": [Q] * 200, "include_pose": False}
        with client.websocket_connect("/robots/ur5/stream") as ws:
            ws.send_text(message("jacobian", **body))
            assert ws.receive_text() == client.post("/robots/ur5/jacobian", json=body).text
            assert client.app.state.body_budget.pending == 0  # counted while in flight, given back once answered


def test_a_compute_over_a_limit_answers_413_before_any_work(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, max_answer_bytes=2**16) as client, client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("fk", qs=[Q] * 500, frames="all"))
        error = json.loads(ws.receive_text())
        assert error["status"] == 413 and "KINSERVE_MAX_ANSWER_BYTES" in error["detail"]


def test_an_unknown_robot_is_refused_with_404_before_the_handshake(client: TestClient) -> None:
    with pytest.raises(WebSocketDenialResponse) as refused, client.websocket_connect("/robots/ur6/stream"):
        pass
    assert refused.value.status_code == 404
    assert "unknown robot 'ur6'" in refused.value.json()["detail"]


def test_the_token_is_needed_when_compute_is_protected(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, api_token="s3cret", protect_compute=True) as client:
        for headers in ({}, {"authorization": "Bearer wrong"}):
            with pytest.raises(WebSocketDenialResponse) as refused, client.websocket_connect("/robots/ur5/stream", headers=headers):
                pass
            assert refused.value.status_code == 401 and "Authorization: Bearer" in refused.value.json()["detail"]
        with client.websocket_connect("/robots/ur5/stream", headers={"authorization": "Bearer s3cret"}) as ws:
            ws.send_text(message("jacobian", q=Q))
            assert "jacobian" in json.loads(ws.receive_text())


def test_the_token_is_not_needed_when_only_writes_are_protected(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, api_token="s3cret", cors_origins=["http://lab.example"]) as client:  # CORS passes it too
        with client.websocket_connect("/robots/ur5/stream") as ws:
            ws.send_text(message("fk", q=Q))
            assert "poses" in json.loads(ws.receive_text())


def test_an_idle_stream_is_closed_with_4408(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, stream_idle_seconds=0.3) as client, client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("fk", q=Q))
        ws.receive_text()
        began = time.monotonic()
        closed = ws.receive()
        assert closed["type"] == "websocket.close" and closed["code"] == IDLE_CLOSE
        assert "KINSERVE_STREAM_IDLE_SECONDS" in closed["reason"]
        assert 0.2 < time.monotonic() - began < 3
        assert client.app.state.streams.open == 0


def test_a_stream_in_use_is_not_idle(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, stream_idle_seconds=0.4) as client, client.websocket_connect("/robots/ur5/stream") as ws:
        for _ in range(8):  # 1.2 s of use, a message every 0.15 s
            time.sleep(0.15)
            ws.send_text(message("fk", q=Q))
            assert "poses" in json.loads(ws.receive_text())


def test_the_worker_refuses_the_stream_past_its_cap_with_503(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, max_streams=2) as client:
        with client.websocket_connect("/robots/ur5/stream"), client.websocket_connect("/robots/panda/stream"):
            with pytest.raises(WebSocketDenialResponse) as refused, client.websocket_connect("/robots/ur5/stream"):
                pass
            assert refused.value.status_code == 503 and refused.value.headers["retry-after"] == "1"
            assert "KINSERVE_MAX_STREAMS" in refused.value.json()["detail"]
            assert client.app.state.streams.open == 2
            assert client.post("/robots/ur5/fk", json={"q": Q}).status_code == 200  # the POST routes still answer
        with client.websocket_connect("/robots/ur5/stream") as ws:  # slots are given back
            ws.send_text(message("fk", q=Q))
            assert "poses" in json.loads(ws.receive_text())


def test_the_stream_cap_is_at_most_half_the_connection_cap(tmp_path: Path, served: str) -> None:
    with make_client(tmp_path, served, max_streams=500, max_connections=100) as client:
        assert client.app.state.streams.limit == 50


@dataclass(frozen=True)
class Slow:
    """A stand-in call for a test op that blocks in the compute pool until released."""

    i: int
    batched: bool = False
    size: int = 1

    def describe(self) -> str:
        return f"slow message {self.i}"


def slow_op(release: threading.Event, started: list[int]) -> Op:
    def work(call: Slow, context: Any) -> Work:
        def compute() -> Answer:
            started.append(call.i)
            release.wait(10)
            return Answer({"i": [call.i]})

        return Work(cost.Cost(compute_us=1e5, work_bytes=0, answer_bytes=1000), compute)  # 0.1 s: in the pool

    return Op(lambda data, robot, settings, path: Slow(data["i"]), work)


def test_more_than_eight_unanswered_messages_are_throttled_not_buffered(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    release, started = threading.Event(), []
    monkeypatch.setitem(OPS, "slow", slow_op(release, started))
    streams, budget = client.app.state.streams, client.app.state.answer_budget
    with client.websocket_connect("/robots/ur5/stream") as ws:
        for i in range(30):
            ws.send_text(message("slow", i=i))
        deadline = time.monotonic() + 5
        while streams.in_flight < MAX_IN_FLIGHT and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)  # the stream stops reading: the other 22 wait in the connection, not in the server
        assert streams.in_flight == MAX_IN_FLIGHT == 8
        assert budget.pending == 8 * 1000  # the unsent answers are reserved in the answer budget
        release.set()
        answers = [json.loads(ws.receive_text()) for _ in range(30)]
        assert [a["i"] for a in answers] == list(range(30))  # in order
        assert streams.peak_in_flight == MAX_IN_FLIGHT
    deadline = time.monotonic() + 5
    while (streams.in_flight or budget.pending) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert streams.in_flight == 0 and budget.pending == 0


def test_an_answer_computed_later_does_not_overtake_an_earlier_one(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    release, started = threading.Event(), []
    monkeypatch.setitem(OPS, "slow", slow_op(release, started))
    with client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("slow", i=0))  # in the pool, blocked
        ws.send_text(message("fk", q=Q))  # inline, ready at once
        ws.send_text(message("jacobian", q=Q[:2]))  # an error, ready at once
        time.sleep(0.2)
        release.set()
        assert json.loads(ws.receive_text()) == {"form": "single", "i": 0}
        assert "poses" in json.loads(ws.receive_text())
        assert json.loads(ws.receive_text())["status"] == 422
    if isinstance(client.app, DirectServer):
        assert client.app.taken == 1  # the first only: the others came with it unanswered, and were received after it


def test_the_answer_budget_refuses_a_message_with_503_and_the_stream_goes_on(client: TestClient) -> None:
    budget = client.app.state.answer_budget
    held = budget.reserve(budget.limit, "another request")  # the worker's budget, all taken
    try:
        with client.websocket_connect("/robots/ur5/stream") as ws:
            ws.send_text(message("fk", q=Q))
            error = json.loads(ws.receive_text())
            assert error["status"] == 503 and error["retry_after"] == 1
            assert "KINSERVE_MAX_PENDING_ANSWER_BYTES" in error["detail"]
            held.release()
            ws.send_text(message("fk", q=Q))
            assert "poses" in json.loads(ws.receive_text())
    finally:
        held.release()


def test_a_robot_deleted_while_streaming_answers_404_and_the_stream_stays_open(client: TestClient) -> None:
    urdf = "<robot name='w'><link name='a'/><link name='b'/><joint name='j' type='continuous'><parent link='a'/><child link='b'/></joint></robot>"
    robot_id = client.post("/robots", json={"urdf": urdf}).json()["id"]
    with client.websocket_connect(f"/robots/{robot_id}/stream") as ws:
        ws.send_text(message("fk", q=[0.5]))
        assert "poses" in json.loads(ws.receive_text())
        assert client.delete(f"/robots/{robot_id}").status_code == 204
        ws.send_text(message("fk", q=[0.5]))
        assert json.loads(ws.receive_text())["status"] == 404
        ws.send_text(message("fk", q=[0.5]))
        assert json.loads(ws.receive_text())["status"] == 404


def test_stream_metrics_are_exposed(client: TestClient) -> None:
    with client.websocket_connect("/robots/ur5/stream") as ws:
        ws.send_text(message("fk", q=Q))
        ws.receive_text()
        text = client.get("/metrics").text
        assert "kinserve_streams_open 1.0" in text
        assert 'kinserve_stream_messages_total{op="fk",status="200"}' in text
        assert "kinserve_stream_messages_in_flight 0.0" in text


def test_the_stream_is_described_where_the_docs_are(client: TestClient) -> None:
    document = client.get("/openapi.json").json()
    assert "/robots/{robot_id}/stream" in document["info"]["description"]
    assert "op must be one of" not in document["info"]["description"]  # a description, not an error
