"""The client's stream socket (``kinserve.stream._Socket``) against a scripted WebSocket server in a thread: what a
real server may send besides answers (pings while the stream is idle, fragmented and binary messages, a close
frame, the end of the connection) and a refused handshake."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.frames import Frame, Opcode
from websockets.http11 import Request
from websockets.server import ServerProtocol

import kinserve.stream as stream
from kinserve.stream import _Socket

from ..ports import free_port

Script = Callable[[socket.socket, ServerProtocol], None]


def _events(conn: socket.socket, server: ServerProtocol, deadline: float) -> list[Any]:
    """What the client sent next (at least one event), read until ``deadline`` (monotonic)."""
    while True:
        events = server.events_received()
        if events:
            return events
        conn.settimeout(max(0.01, deadline - time.monotonic()))
        data = conn.recv(1 << 16)
        if not data:
            return []
        server.receive_data(data)
        conn.sendall(b"".join(server.data_to_send()))


@contextmanager
def scripted(script: Script, accept: bool = True) -> Iterator[str]:
    """A one-connection WebSocket server on a free loopback port running ``script`` after the handshake."""
    listener = socket.create_server(("127.0.0.1", free_port()))
    failures: list[BaseException] = []

    def run() -> None:
        try:
            conn, _ = listener.accept()
            with conn:
                server = ServerProtocol()
                (request,) = _events(conn, server, time.monotonic() + 5)
                assert isinstance(request, Request)
                if accept:
                    server.send_response(server.accept(request))
                else:
                    server.send_response(server.reject(404, '{"detail":"unknown robot \'nope\'"}'))
                conn.sendall(b"".join(server.data_to_send()))
                if accept:
                    script(conn, server)
        except BaseException as exc:  # noqa: BLE001  reported by the test
            failures.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield f"ws://127.0.0.1:{listener.getsockname()[1]}/robots/ur5/stream"
        thread.join(10)
    finally:
        listener.close()
    assert not failures, failures


def test_an_idle_stream_answers_the_servers_pings(monkeypatch: pytest.MonkeyPatch) -> None:
    """Between calls nothing reads the socket: the keepalive thread answers pings, as websockets' client does."""
    monkeypatch.setattr(stream, "KEEPALIVE", 0.05)
    pongs: list[bytes] = []

    def ping_twice(conn: socket.socket, server: ServerProtocol) -> None:
        for payload in (b"one", b"two"):
            server.send_ping(payload)
            conn.sendall(b"".join(server.data_to_send()))
            for event in _events(conn, server, time.monotonic() + 5):
                assert isinstance(event, Frame) and event.opcode is Opcode.PONG
                pongs.append(bytes(event.data))

    with scripted(ping_twice) as url:
        ws = _Socket(url, None, 5)
        deadline = time.monotonic() + 5
        while len(pongs) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)  # no call: the keepalive reads
        ws.close()
    assert pongs == [b"one", b"two"]


def test_answers_come_whole_text_binary_or_in_fragments_and_a_ping_between_is_answered() -> None:
    def answer(conn: socket.socket, server: ServerProtocol) -> None:
        for event in _events(conn, server, time.monotonic() + 5):
            assert isinstance(event, Frame) and bytes(event.data) == b'{"op":"fk"}'
        server.send_ping(b"p")
        server.send_text(b'{"a":', fin=False)
        server.send_continuation(b"1}", fin=True)
        server.send_binary(b"\x00\x01")
        conn.sendall(b"".join(server.data_to_send()))
        (pong,) = _events(conn, server, time.monotonic() + 5)
        assert pong.opcode is Opcode.PONG
        server.send_close(1000)
        conn.sendall(b"".join(server.data_to_send()))
        _events(conn, server, time.monotonic() + 5)  # the client's close frame

    with scripted(answer) as url:
        ws = _Socket(url, {"authorization": "Bearer t"}, 5)
        ws.send('{"op":"fk"}')
        assert ws.recv(5) == '{"a":1}'
        assert ws.recv(5) == b"\x00\x01"
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(5)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1000
        ws.close()


def test_the_close_frame_is_raised_with_its_code_and_the_end_of_the_connection_without_one() -> None:
    def idle_close(conn: socket.socket, server: ServerProtocol) -> None:
        server.send_close(4408, "idle for 1 s (KINSERVE_STREAM_IDLE_SECONDS)")
        conn.sendall(b"".join(server.data_to_send()))
        _events(conn, server, time.monotonic() + 5)

    with scripted(idle_close) as url:
        ws = _Socket(url, None, 5)
        time.sleep(0.2)  # the close frame waits unread, as after an idle period
        with pytest.raises(ConnectionClosed) as closed:
            ws.send('{"op":"fk"}')
            ws.recv(5)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 4408
        assert "KINSERVE_STREAM_IDLE_SECONDS" in closed.value.rcvd.reason
        ws.close()

    with scripted(lambda conn, server: None) as url:  # the server just goes
        ws = _Socket(url, None, 5)
        with pytest.raises(ConnectionClosed) as lost:
            ws.recv(5)
        assert lost.value.rcvd is None
        ws.close()


def test_a_refused_handshake_raises_invalid_status_with_the_servers_answer() -> None:
    with scripted(lambda conn, server: None, accept=False) as url, pytest.raises(InvalidStatus) as refused:
        _Socket(url, None, 5)
    assert refused.value.response.status_code == 404
    assert b"unknown robot 'nope'" in refused.value.response.body


def test_a_timeout_is_raised_as_timeout_error() -> None:
    released = threading.Event()
    with scripted(lambda conn, server: released.wait(5)) as url:
        ws = _Socket(url, None, 5)
        with pytest.raises(TimeoutError):
            ws.recv(0.1)
        released.set()
        ws.close()
