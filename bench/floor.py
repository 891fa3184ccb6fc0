"""The floor a single request is measured against: a minimal FastAPI app on the same uvicorn (httptools, asyncio's
loop) answering ``POST /robots/ur5/jacobian`` with a fixed 6×6 JSON, and ``GET /health`` (the readiness probe of
tests/live.py). bench/bench.py times it with the same client as the service, in the same rounds:

    python -m uvicorn bench.floor:app --http httptools --loop asyncio --no-access-log \\
        --ws app.server:GuardedWebSocketProtocol

``GET /robots/ur5/stream`` is the stream's floor: a WebSocket answering every message with the same fixed JSON,
taken as the server reads it where the server offers that (the service's protocol, ``app.server.DIRECT``), else
through ASGI (``--ws websockets-sansio``, uvicorn's own protocol).
"""

from __future__ import annotations

from typing import Any

import orjson
from fastapi import FastAPI, Request, Response, WebSocket

from app.server import DIRECT

app = FastAPI()
JACOBIAN = orjson.dumps({"jacobian": [[0.123456789] * 6] * 6})


@app.post("/robots/ur5/jacobian")
async def jacobian(request: Request) -> Response:
    await request.body()
    return Response(JACOBIAN, media_type="application/json")


@app.websocket("/robots/ur5/stream")
async def stream(websocket: WebSocket) -> None:
    await websocket.accept()
    direct: dict[str, Any] | None = websocket.scope.get("extensions", {}).get(DIRECT)
    if direct is not None:
        send_now = direct["send"]

        def take(raw: str | bytes) -> bool:
            send_now(JACOBIAN, not isinstance(raw, str))
            return True

        direct["attach"](take)
    receive, send, text = websocket.receive, websocket.send, JACOBIAN.decode()
    try:
        while (await receive())["type"] != "websocket.disconnect":
            await send({"type": "websocket.send", "text": text})
    finally:
        if direct is not None:
            direct["attach"](None)


@app.get("/health")
async def health() -> Response:
    return Response(b'{"status":"ok"}', media_type="application/json")
