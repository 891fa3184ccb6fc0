"""The page's HTTP side (issue #13): security headers, 405 `Allow`, HEAD on every GET route, token on the GET routes."""

from __future__ import annotations

import http.client
import time
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.api.edge.headers import PAGE_CSP, REDOC_CSP
from app.config import Settings
from app.main import WEB_DIR, create_app

from ..live import live_server

PAGE_FILES = ["/", "/static/app.js", "/static/style.css", "/static/index.html"]
NOT_IN_SCHEMA_GETS = ["/", "/docs", "/redoc", "/openapi.json", "/static/swagger-init.js", *PAGE_FILES[1:]]
EXAMPLE = {"robot_id": "ur5", "path": "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"}


def test_page_and_static_files_carry_the_csp_and_friends(client: TestClient) -> None:
    for path in PAGE_FILES:
        r = client.get(path)
        assert r.status_code == 200, path
        csp = r.headers["content-security-policy"]
        assert csp == PAGE_CSP
        for directive in (
            "script-src 'self'",
            "style-src 'self'",
            "object-src 'none'",
            "base-uri 'none'",
            "frame-ancestors 'none'",
        ):
            assert directive in csp
        assert "unsafe-inline" not in csp and "unsafe-eval" not in csp and "http" not in csp
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "no-referrer"
    # a 404 under /static is a page resource too
    assert client.get("/static/missing.js").headers["content-security-policy"] == PAGE_CSP


def test_docs_run_under_an_origin_only_script_policy(client: TestClient) -> None:
    """/docs has the page's policy (Swagger UI starts from a script file); /redoc also allows inline styles and a
    blob: worker, which ReDoc needs; neither page has inline script or loads anything from elsewhere."""
    assert client.get("/docs").headers["content-security-policy"] == PAGE_CSP
    assert client.get("/redoc").headers["content-security-policy"] == REDOC_CSP
    assert "script-src 'self';" in REDOC_CSP and "'unsafe-eval'" not in REDOC_CSP
    for path in ("/docs", "/redoc"):
        r = client.get(path)
        assert r.headers["x-content-type-options"] == "nosniff"
        parser = _Inline()
        parser.feed(r.text)
        assert parser.found == [], (path, parser.found)
    assert client.get("/health").headers["x-content-type-options"] == "nosniff"
    assert "content-security-policy" not in client.get("/health").headers


class _Inline(HTMLParser):
    """Collects whatever a CSP without 'unsafe-inline' would block in a document."""

    def __init__(self) -> None:
        super().__init__()
        self.found: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        names = {k for k, _ in attrs}
        if tag == "script" and "src" not in names:
            self.found.append("inline <script>")
        if tag == "style":
            self.found.append("<style>")
        self.found += [f"{tag} {k}=" for k in names if k == "style" or k.startswith("on")]
        href = dict(attrs).get("href") or dict(attrs).get("src") or ""
        if href.startswith(("http:", "https:", "//", "javascript:")):
            self.found.append(f"{tag} loads {href}")


def test_index_html_has_no_inline_script_style_or_handlers() -> None:
    parser = _Inline()
    parser.feed((WEB_DIR / "index.html").read_text())
    assert parser.found == []


ALLOW = [
    ("PUT", "/robots", "GET, HEAD, POST"),
    ("PATCH", "/robots/ur5", "DELETE, GET, HEAD"),
    ("GET", "/robots/ur5/jacobian", "POST"),
    ("PUT", "/robots/upload", "POST"),  # the most specific routes: not GET/DELETE /robots/{robot_id}
    ("POST", "/robots/catalog", "GET, HEAD"),  # the catalog, not a robot named "catalog"
    ("POST", "/health", "GET, HEAD"),
    ("DELETE", "/", "GET, HEAD"),
    ("POST", "/static/app.js", "GET, HEAD"),
    ("PUT", "/static/missing.js", "GET, HEAD"),
    ("GET", "/transforms/twist", "POST"),
    ("DELETE", "/robots/ur5/transforms/wrench", "POST"),
    ("POST", "/docs", "GET, HEAD"),
    ("POST", "/openapi.json", "GET, HEAD"),
]


@pytest.mark.parametrize(("method", "path", "allow"), ALLOW)
def test_405_lists_every_method_of_the_path(client: TestClient, method: str, path: str, allow: str) -> None:
    r = client.request(method, path)
    assert r.status_code == 405, r.text
    assert r.headers["allow"] == allow


def get_paths(client: TestClient) -> list[str]:
    schema = client.get("/openapi.json").json()
    paths = [p.format(**EXAMPLE) for p, ops in schema["paths"].items() if "get" in ops]
    return paths + NOT_IN_SCHEMA_GETS


def test_every_get_route_is_tested_for_head(client: TestClient) -> None:
    paths = get_paths(client)
    assert {"/health", "/robots", "/robots/catalog", "/robots/ur5", "/", "/static/app.js"} <= set(paths)


def test_head_answers_every_get_route_like_get_without_a_body(client: TestClient) -> None:
    for path in get_paths(client):
        got = client.get(path)
        head = client.head(path)
        assert got.status_code == 200, path
        assert head.status_code == 200, (path, head.text)
        assert head.content == b"", path
        assert head.headers["content-type"] == got.headers["content-type"], path
        if "content-length" in got.headers and path != "/openapi.json":
            assert head.headers["content-length"] == got.headers["content-length"], path
    assert client.head("/robots/no-such-robot").status_code == 404
    assert client.head("/robots/ur5/jacobian").status_code == 405
    assert client.head("/robots/ur5/jacobian").headers["allow"] == "POST"


LIVE_HEADS = ["/health", "/robots/catalog", "/static/app.js", "/openapi.json"]


def test_head_over_a_socket_keeps_the_connection_and_logs_only_the_access_line(tmp_path: Path) -> None:
    """Through uvicorn: each HEAD answers the GET's status and headers without a body on one keep-alive
    connection, the next request on it is served, and the server logs one access line per request, no error."""
    with live_server(tmp_path / "data", env={"KINSERVE_LOG_LEVEL": "info"}) as server:
        conn = http.client.HTTPConnection(server.url.removeprefix("http://"), timeout=30)
        conn.connect()
        sock = conn.sock
        for path in LIVE_HEADS:
            conn.request("HEAD", path)
            head = conn.getresponse()
            assert (head.status, head.read()) == (200, b""), path
            assert head.getheader("connection") is None, path
            conn.request("GET", path)
            got = conn.getresponse()
            body = got.read()
            assert got.status == 200 and body, path
            assert head.getheader("content-type") == got.getheader("content-type"), path
            assert head.getheader("content-length") in (None, str(len(body))), path
        conn.request("GET", "/health")
        after = conn.getresponse()
        assert after.status == 200 and after.read().startswith(b"{"), "a GET after the HEADs"
        assert conn.sock is sock, "the connection was reopened: the server dropped it"
        conn.close()
        sent = [f"] {method} {path} " for path in LIVE_HEADS for method in ("HEAD", "GET")]
        deadline = time.monotonic() + 10  # a request's access line follows its answer (a file is closed first)
        while not all(s in (log := server.stderr.read_text()) for s in sent) and time.monotonic() < deadline:
            time.sleep(0.05)
    assert "Traceback" not in log, log[-3000:]
    served = [line for line in log.splitlines() if "kinserve.access" in line]
    logged = [line.split("] ", 1)[1].rsplit(" ", 3)[0] for line in served]  # "HEAD /health" from "...] HEAD /health 200 0.5 ms"
    # one line each, in the order their requests ended, which is not always the order they were answered in
    assert sorted(m for m in logged if m.startswith("HEAD ")) == sorted(f"HEAD {p}" for p in LIVE_HEADS), log[-3000:]
    assert "GET /static/app.js" in logged, log[-3000:]  # the path sent, not the one the mount left in the scope
    others = [line for line in log.splitlines() if line not in served and " INFO uvicorn.error " not in line]
    assert others == [], others


def test_openapi_has_no_head_or_duplicate_operations(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    ids = [op["operationId"] for ops in schema["paths"].values() for op in ops.values()]
    assert len(ids) == len(set(ids))
    assert not any("head" in ops for ops in schema["paths"].values())


@pytest.fixture
def protected(tmp_path: Path) -> TestClient:
    return TestClient(create_app(Settings(data_dir=tmp_path / "data", api_token="s3cret", protect_compute=True)))


GUARDED_GETS = ["/robots", "/robots/catalog", "/robots/ur5", "/robots/ur5/urdf", f"/robots/ur5/meshes/{EXAMPLE['path']}", "/robots/no-such-robot"]


def test_protect_compute_guards_the_robot_get_routes(protected: TestClient) -> None:
    good = {"authorization": "Bearer s3cret"}
    for path in GUARDED_GETS:
        assert protected.get(path).status_code == 401, path
        assert protected.head(path).status_code == 401, path
        assert protected.get(path, headers={"authorization": "Bearer wrong"}).status_code == 401, path
        assert protected.get(path, headers=good).status_code == (404 if "no-such" in path else 200), path
    for path in ("/health", "/", "/static/app.js"):
        assert protected.get(path).status_code == 200, path


def test_without_protect_compute_the_get_routes_stay_open(tmp_path: Path) -> None:
    client = TestClient(create_app(Settings(data_dir=tmp_path / "data", api_token="s3cret")))
    for path in GUARDED_GETS[:3]:
        assert client.get(path).status_code == 200, path
    assert client.post("/robots", json={"builtin": "ur5"}).status_code == 401


def test_every_module_the_page_imports_is_served_as_javascript_from_this_origin(client: TestClient) -> None:
    """The page is ES modules (app.js → api.js, scene.js, map.js → the vendored three.js and urdf-loader): every
    import, followed from app.js, is a relative path that answers 200 as JavaScript under the page's policy."""
    import posixpath
    import re

    todo, seen = ["/static/app.js"], set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        r = client.get(path)
        assert r.status_code == 200, path
        assert r.headers["content-type"].startswith("text/javascript"), (path, r.headers["content-type"])
        assert r.headers["content-security-policy"] == PAGE_CSP
        for spec in re.findall(r"^(?:import|export)\b[^;]*?\bfrom\s+['\"]([^'\"]+)['\"]", r.text, re.M | re.S):
            assert spec.startswith("./") or spec.startswith("../"), (path, spec)  # no bare or remote specifier
            todo.append(posixpath.normpath(posixpath.join(posixpath.dirname(path), spec)))
    assert "/static/vendor/three/build/three.core.js" in seen and "/static/vendor/urdf-loader/URDFLoader.js" in seen
    assert len(seen) >= 15, sorted(seen)


def test_the_vendored_page_modules_are_pinned_with_their_licences() -> None:
    versions = (WEB_DIR / "vendor/VERSIONS").read_text()
    assert "three 0.187.0 MIT sha512-" in versions and "urdf-loader 0.13.1 Apache-2.0 sha512-" in versions
    assert "Copyright" in (WEB_DIR / "vendor/three/LICENSE").read_text()
    assert "Apache License" in (WEB_DIR / "vendor/urdf-loader/LICENSE").read_text()
    assert "California Institute of Technology" in (WEB_DIR / "vendor/urdf-loader/LICENSE-NOTICE.md").read_text()
    script = (WEB_DIR.parents[1] / "scripts/vendor_page.sh").read_text()
    assert "THREE=0.187.0" in script and "URDF_LOADER=0.13.1" in script
