"""The floor a single request is measured against: a minimal FastAPI app on the same uvicorn (httptools, asyncio's
loop) answering ``POST /robots/ur5/jacobian`` with a fixed 6×6 JSON, and ``GET /health`` (the readiness probe of
tests/live.py). bench/bench.py times it with the same client as the service, in the same rounds:

    python -m uvicorn bench.floor:app --http httptools --loop asyncio --no-access-log
"""

from __future__ import annotations

import orjson
from fastapi import FastAPI, Request, Response

app = FastAPI()
JACOBIAN = orjson.dumps({"jacobian": [[0.123456789] * 6] * 6})


@app.post("/robots/ur5/jacobian")
async def jacobian(request: Request) -> Response:
    await request.body()
    return Response(JACOBIAN, media_type="application/json")


@app.get("/health")
async def health() -> Response:
    return Response(b'{"status":"ok"}', media_type="application/json")
