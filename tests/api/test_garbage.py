"""A refused request leaves nothing for the cyclic GC: the frames an error passed through (holding the request, a
parsed body, a URDF's element tree) are freed when it is answered, not kept in a reference cycle with the future
it came through. A flood of refused requests made such cycles by the hundred thousand, and each collection of
them paused the event loop for ~200 ms."""

from __future__ import annotations

import gc
from pathlib import Path
from types import FrameType

import orjson
import pytest
from fastapi.testclient import TestClient

from ..attacks import chain_urdf

APP = str(Path(__file__).resolve().parents[2] / "app")

REFUSED = {
    "unknown robot (404, looked up in a worker thread)": ("/robots/nope/fk", {"q": [0.1] * 6}, 404),
    "URDF over the joint limit (413, from the compute pool through a worker thread)": ("/robots", {"urdf": chain_urdf(999)}, 413),
    "body over the frame limit (413, parsed in a parse process)": ("/robots/puma560/fk", {"q": [0] * 6, "frames": ["tool"] * 600_000}, 413),
    "wrong q length (422)": ("/robots/ur5/jacobian", {"q": [0.1] * 5}, 422),
    "IK batch over the compute limit (413)": ("/robots/ur5/ik", {"targets": [{"translation": [0.4, 0.1, 0.4]}] * 10_000, "restarts": 8}, 413),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_refused_request_leaves_no_frame_for_the_cyclic_gc(client: TestClient, case: str) -> None:
    path, body, status = REFUSED[case]
    raw = orjson.dumps(body)
    headers = {"content-type": "application/json"}
    assert client.post(path, content=raw, headers=headers).status_code == status  # warm: models built, pools started
    gc.collect()
    gc.garbage.clear()
    gc.disable()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        for _ in range(3):
            assert client.post(path, content=raw, headers=headers).status_code == status
        gc.collect()
        kept = sorted({f"{o.f_code.co_name} ({o.f_code.co_filename.removeprefix(APP)})" for o in gc.garbage if isinstance(o, FrameType) and o.f_code.co_filename.startswith(APP)})
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        gc.enable()
    assert not kept, f"frames of the service's code left in reference cycles: {kept}"
