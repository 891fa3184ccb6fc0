"""The compute routes served without FastAPI's router (app/api/edge/direct.py) answer exactly as through it."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api.answers.responses import npy_header
from app.api.edge.direct import direct_routes
from app.config import Settings
from app.main import create_app

# every compute route, good and bad requests: single, batch, .npy both ways, 4xx of each kind
REQUESTS: list[tuple[str, dict | bytes, dict[str, str]]] = [
    ("/robots/ur5/fk", {"q": [0.1] * 6, "frames": "all"}, {}),
    ("/robots/ur5/fk", {"qs": [[0.1] * 6, [0.2] * 6]}, {}),
    ("/robots/ur5/jacobian", {"q": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}, {}),
    ("/robots/ur5/jacobian", {"qs": [[0.1] * 6] * 3, "reference": "local", "point": [0, 0, 0.1]}, {}),
    ("/robots/ur5/jacobian", {"q": [0.1] * 6}, {"accept": "application/x-npy"}),
    ("/robots/ur5/jacobian", {"q": [0.1] * 5}, {}),  # 422: wrong length
    ("/robots/ur5/jacobian", {"q": [0.1] * 6, "frame": "nowhere"}, {}),  # 404: unknown frame
    ("/robots/ur5/jacobian", {"q": [0.1] * 6, "colour": "red"}, {}),  # 422: unknown field
    ("/robots/ur5/jacobian", b'{"q": [', {}),  # 422: malformed JSON
    ("/robots/ur5/jacobian", {"qs": [[0.0] * 6] * 100_001}, {}),  # 413: over the batch limit
    ("/robots/nowhere/jacobian", {"q": [0.0]}, {}),  # 404: unknown robot
    ("/robots/ur5/velocity", {"q": [0.1] * 6, "qdot": [1, 0, 0, 0, 0, 0]}, {}),
    ("/robots/ur5/inverse-velocity", {"q": [0.1] * 6, "twist": [0.1, 0, 0, 0, 0, 0], "method": "dls"}, {}),
    ("/robots/ur5/torques", {"qs": [[0.1] * 6] * 2, "wrench": [0, 0, 5, 0, 0, 0]}, {}),
    ("/robots/ur5/conditioning", {"q": [0.1] * 6}, {}),
    ("/robots/ur5/transforms/twist", {"q": [0.1] * 6, "twist": [1, 0, 0, 0, 0, 1], "from_frame": "tool0", "to_frame": "base_link"}, {}),
    ("/robots/ur5/transforms/wrench", {"q": [0.1] * 6, "wrench": [1, 0, 0, 0, 0, 1], "from_frame": "tool0", "to_frame": "base_link"}, {}),
    ("/robots/ur5/inverse-dynamics", {"q": [0.1] * 6, "qdot": [0.0] * 6, "qddot": [0.0] * 6}, {}),
    ("/robots/ur5/mass-matrix", {"q": [0.1] * 6}, {}),
    ("/robots/ur5/dynamics-terms", {"q": [0.1] * 6, "qdot": [0.1] * 6}, {}),
    ("/robots/ur5/forward-dynamics", {"q": [0.1] * 6, "qdot": [0.0] * 6, "tau": [0.0] * 6}, {}),
    ("/robots/ur5/ik", {"target": {"translation": [0.3, 0.1, 0.4], "rpy": [0, 3.1, 0]}, "random_seed": 1}, {}),
    ("/robots/ur5/ik", {"targets": [{"translation": [0.3, 0.1, 0.4], "rpy": [0, 3.1, 0]}] * 2, "restarts": 2}, {}),
    ("/robots/ur5/collisions", {"q": [0.1] * 6, "distance": True}, {}),
    ("/robots/ur5/jacobian/", {"q": [0.1] * 6}, {}),  # not a route (trailing slash): FastAPI's answer
]


def routed(settings: Settings, direct: bool) -> TestClient:
    app = create_app(settings)
    if not direct:  # the same app, every request through FastAPI's router
        assert app.edge is not None
        app.edge.direct = {}
    return TestClient(app)


@pytest.fixture(scope="module")
def clients(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, TestClient]]:
    settings = Settings(data_dir=Path(tmp_path_factory.mktemp("data")))
    with routed(settings, True) as direct, routed(settings, False) as through_router:
        yield direct, through_router


def test_every_compute_route_is_served_directly() -> None:
    """A new compute route with the same shape (one dependency of the request and robot id) is found at startup."""
    found = direct_routes(create_app(Settings()).router.routes)
    assert sorted(found) == sorted(
        "fk jacobian velocity inverse-velocity torques conditioning transforms/twist transforms/wrench inverse-dynamics "
        "mass-matrix dynamics-terms forward-dynamics ik collisions".split()
    )


@pytest.mark.parametrize(("path", "body", "headers"), REQUESTS, ids=[f"{i}:{r[0]}" for i, r in enumerate(REQUESTS)])
def test_direct_answers_equal_the_routers(
    clients: tuple[TestClient, TestClient], path: str, body: dict | bytes, headers: dict[str, str]
) -> None:
    direct, through_router = clients
    send = {"content": body, "headers": {"content-type": "application/json", **headers}} if isinstance(body, bytes) else {"json": body, "headers": headers}
    a, b = direct.post(path, **send), through_router.post(path, **send)  # type: ignore[arg-type]
    assert a.status_code == b.status_code, (a.text[:300], b.text[:300])
    assert a.content == b.content
    drop = {"x-request-id", "date"}
    assert {k: v for k, v in a.headers.items() if k not in drop} == {k: v for k, v in b.headers.items() if k not in drop}


def test_npy_bodies_and_other_methods(clients: tuple[TestClient, TestClient]) -> None:
    direct, through_router = clients
    array = np.zeros((3, 6))
    npy = npy_header((3, 6)) + array.tobytes()
    for c in (direct, through_router):
        r = c.post("/robots/ur5/jacobian?reference=local", content=npy, headers={"content-type": "application/x-npy", "accept": "application/x-npy"})
        assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy"
    same = [c.post("/robots/ur5/jacobian?reference=local", content=npy, headers={"content-type": "application/x-npy"}).content for c in (direct, through_router)]
    assert same[0] == same[1]
    # a GET or PUT on a compute path is FastAPI's 405, with every method the path allows
    for method in ("GET", "PUT"):
        a, b = direct.request(method, "/robots/ur5/jacobian"), through_router.request(method, "/robots/ur5/jacobian")
        assert a.status_code == b.status_code == 405 and a.headers["allow"] == b.headers["allow"] == "POST"


def test_metrics_label_direct_requests_by_their_route_template(clients: tuple[TestClient, TestClient]) -> None:
    direct, _ = clients
    direct.post("/robots/ur5/transforms/twist", json={"q": [0.0] * 6, "twist": [0] * 6, "from_frame": "tool0", "to_frame": "base_link"})
    text = direct.get("/metrics").text
    assert 'route="/robots/{robot_id}/transforms/twist"' in text


def test_compute_requests_never_reach_the_router(settings: Settings, monkeypatch: pytest.MonkeyPatch) -> None:
    import starlette.routing

    seen: list[str] = []
    through = starlette.routing.Router.__call__

    async def spy(self: starlette.routing.Router, scope: dict, receive: object, send: object) -> None:
        seen.append(scope.get("path", scope["type"]))
        await through(self, scope, receive, send)  # type: ignore[arg-type]

    monkeypatch.setattr(starlette.routing.Router, "__call__", spy)
    with TestClient(create_app(settings)) as c:
        assert c.post("/robots/ur5/jacobian", json={"q": [0.0] * 6}).status_code == 200
        assert c.post("/robots/ur5/jacobian", json={"q": [0.0]}).status_code == 422
        assert c.get("/robots/ur5").status_code == 200
    assert [p for p in seen if p != "lifespan"] == ["/robots/ur5"]
