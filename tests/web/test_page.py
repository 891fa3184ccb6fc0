"""The page at `/` in a real headless Chromium (Debian's, driven by Playwright).

Skipped where /usr/bin/chromium or Playwright is missing, unless
KINSERVE_REQUIRE_BROWSER=1 (as in .ci/run), which turns the skip into a failure.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from xml.sax.saxutils import quoteattr

import httpx
import numpy as np
import pytest

from ..live import LiveServer, live_server

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# Screenshots go to a temporary folder; KINSERVE_ARTIFACTS=tests/web/artifacts refreshes the committed examples.
ARTIFACTS = Path(os.environ.get("KINSERVE_ARTIFACTS") or Path(tempfile.gettempdir()) / "kinserve-artifacts")
# WebGL without a GPU: ANGLE on SwiftShader (Chromium's software Vulkan), asked for explicitly, since the automatic
# fallback to it is deprecated and warns.
ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def _need(condition: bool, why: str) -> None:
    if not condition:
        if os.environ.get("KINSERVE_REQUIRE_BROWSER") == "1":
            pytest.fail(f"browser test prerequisite missing: {why}")
        pytest.skip(why)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("web-data")) as s:
        yield s


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    _need(Path(CHROMIUM).exists(), f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need(False, "playwright is not installed (pip install playwright)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def watch(page: object, errors: list[str], http_errors: bool = True) -> None:
    """Collect script errors, Content-Security-Policy violations and every other console error (Chromium reports
    those on the console); with ``http_errors=False`` the console's "Failed to load resource" lines of answers the
    test expects (401, 422) are left out."""

    def console(m: object) -> None:
        text, kind = m.text, m.type  # type: ignore[attr-defined]
        if "Content Security Policy" in text:
            errors.append(text)
        elif kind == "error" and (http_errors or not text.startswith("Failed to load resource")):
            errors.append(text)

    page.on("pageerror", lambda e: errors.append(str(e)))  # type: ignore[attr-defined]
    page.on("console", console)  # type: ignore[attr-defined]


@pytest.fixture
def page(browser: object, server: LiveServer) -> Iterator[object]:
    page = browser.new_page(viewport={"width": 1366, "height": 900})  # type: ignore[attr-defined]
    errors: list[str] = []
    watch(page, errors, http_errors=False)
    page.goto(server.url + "/?robot=puma560")  # a DH robot: no meshes to load for these tests
    page.wait_for_selector("#jacobian tr")
    yield page
    assert not errors, errors
    page.close()


def set_q(page: object, q: list[float]) -> None:
    """Move every slider as a person would (value + input event), then wait for the panels to follow."""
    before = page.evaluate("document.body.dataset.updated")  # type: ignore[attr-defined]
    page.evaluate(  # type: ignore[attr-defined]
        """q => document.querySelectorAll('#joints input[type=range]').forEach((s, k) => {
            s.value = q[k]; s.dispatchEvent(new Event('input', {bubbles: true})); })""",
        q,
    )
    page.wait_for_function("b => document.body.dataset.updated !== b", arg=before)  # type: ignore[attr-defined]
    page.wait_for_function(  # type: ignore[attr-defined]
        "q => JSON.stringify(JSON.parse(document.querySelector('#jacobian').dataset.q).map(x => +x.toFixed(9))) === JSON.stringify(q.map(x => +x.toFixed(9)))",
        arg=q,
    )


def table(page: object, selector: str) -> np.ndarray:
    rows = page.eval_on_selector_all(  # type: ignore[attr-defined]
        f"{selector} tr", "trs => trs.slice(1).map(tr => [...tr.querySelectorAll('td')].map(td => td.textContent))"
    )
    return np.array(rows, dtype=float)


def select_robot(page: object, name: str) -> None:
    """Pick a robot in the menu and wait until its sliders are built (so later slider moves are not overwritten)."""
    page.wait_for_function("() => document.body.dataset.robot !== undefined")  # type: ignore[attr-defined]
    if page.evaluate("document.body.dataset.robot") == name:  # type: ignore[attr-defined]
        return
    page.select_option("#robot", name)  # type: ignore[attr-defined]
    page.wait_for_function("n => document.body.dataset.robot === n", arg=name)  # type: ignore[attr-defined]


def test_slider_moves_update_the_jacobian_to_the_service_numbers(page: object, server: LiveServer) -> None:
    select_robot(page, "puma560")
    q = [0.3, 0.6, -0.4, 0.2, 0.7, -0.1]
    set_q(page, q)
    shown = table(page, "#jacobian")
    expected = httpx.post(f"{server.url}/robots/puma560/jacobian", json={"q": q}).json()["jacobian"]
    np.testing.assert_allclose(shown, expected, atol=6e-5)  # the page prints 4 decimals
    page.select_option("#reference", "local")  # type: ignore[attr-defined]
    page.wait_for_selector("#jacobian[data-reference='local']")  # type: ignore[attr-defined]
    local = httpx.post(f"{server.url}/robots/puma560/jacobian", json={"q": q, "reference": "local"}).json()["jacobian"]
    np.testing.assert_allclose(table(page, "#jacobian"), local, atol=6e-5)
    assert not page.is_visible("#warning")  # type: ignore[attr-defined]


def test_singularity_warning_at_q5_zero(page: object) -> None:
    select_robot(page, "puma560")
    set_q(page, [0.3, 0.6, -0.4, 0.2, 0.0, -0.1])
    assert page.is_visible("#warning")  # type: ignore[attr-defined]
    assert "Singular" in page.inner_text("#warning")  # type: ignore[attr-defined]
    assert page.inner_text("#cond-number") == "—"  # type: ignore[attr-defined]
    set_q(page, [0.3, 0.6, -0.4, 0.2, 0.02, -0.1])
    assert "Near a singularity" in page.inner_text("#warning")  # type: ignore[attr-defined]


def test_heat_map_renders_and_screenshot(page: object) -> None:
    select_robot(page, "puma560")
    set_q(page, [0.3, 0.6, -0.4, 0.2, 0.7, -0.1])
    page.select_option("#map-x", "1")  # type: ignore[attr-defined]
    page.select_option("#map-y", "2")  # type: ignore[attr-defined]
    page.click("#map-draw")  # type: ignore[attr-defined]
    page.wait_for_selector("#map[data-rendered='961']")  # type: ignore[attr-defined]
    colours = page.evaluate(  # type: ignore[attr-defined]
        """() => { const c = document.getElementById('map'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                  const s = new Set(); for (let i = 0; i < d.length; i += 4 * 97) s.add(d[i] + ',' + d[i+1] + ',' + d[i+2]); return s.size; }"""
    )
    assert colours > 10  # a real map, not a blank or single-colour canvas
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "page.png"), full_page=True)  # type: ignore[attr-defined]
    assert (ARTIFACTS / "page.png").stat().st_size > 10_000


def test_load_a_dh_table_from_the_page(page: object) -> None:
    page.click("#load summary")  # type: ignore[attr-defined]
    page.click("#dh-load")  # type: ignore[attr-defined]
    page.wait_for_function("() => (document.body.dataset.robot || '').startsWith('dh-')")  # type: ignore[attr-defined]
    page.wait_for_function("() => !document.getElementById('load').open")  # type: ignore[attr-defined]  # closed once loaded
    assert "loaded planar2" in page.text_content("#load-status")  # type: ignore[attr-defined]  # shown when it opens again
    set_q(page, [0.0, 0.0])
    np.testing.assert_allclose(table(page, "#jacobian")[:, 0], [0, 2, 0, 0, 0, 1], atol=1e-4)


# ---------------------------------------------------------------- data is text, never markup (issue #13)
IMG = '<img src=x onerror="window.__xss=1">'
SCRIPT = "<script>window.__xss=2</script>"
QUOTED = "\"quoted' & <b>bold</b>"
TIP = "<b>tip</b> & <i>co</i>"


def hostile_urdf() -> str:
    """A minimal valid URDF (base, two revolute joints with limits, two links) whose names are all markup."""
    a = quoteattr

    def joint(name: str, parent: str, child: str) -> str:
        return (
            f'<joint name={a(name)} type="revolute"><parent link={a(parent)}/><child link={a(child)}/>'
            '<origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
        )

    return (
        f'<robot name={a(IMG)}><link name="base"/><link name={a(QUOTED)}/><link name={a(TIP)}/>'
        f"{joint(IMG, 'base', QUOTED)}{joint(SCRIPT, QUOTED, TIP)}</robot>"
    )


def assert_inert(page: object) -> None:
    """No markup from data became an element, and no script from data ran."""
    assert page.evaluate("window.__xss") is None  # type: ignore[attr-defined]
    counts = page.evaluate(  # type: ignore[attr-defined]
        "() => ['img', 'script', 'b', 'i'].map(t => document.getElementsByTagName(t).length)"
    )
    assert counts == [0, 1, 0, 0], counts  # the one script is /static/app.js (a module; it imports the others)


def test_names_from_the_service_show_as_text(page: object, server: LiveServer) -> None:
    r = httpx.post(f"{server.url}/robots", json={"urdf": hostile_urdf()})
    assert r.status_code in (200, 201), r.text
    robot = r.json()
    assert robot["name"] == IMG and [j["name"] for j in robot["joints"]] == [IMG, SCRIPT]
    assert robot["tip_frame"] == TIP and QUOTED in robot["frames"]
    page.reload()  # type: ignore[attr-defined]
    page.wait_for_selector("#jacobian tr")  # type: ignore[attr-defined]
    select_robot(page, robot["id"])
    page.wait_for_function("() => document.querySelectorAll('#torques th').length === 2")  # type: ignore[attr-defined]
    set_q(page, [0.3, -0.2])
    names = [IMG, SCRIPT]
    texts = lambda sel: page.eval_on_selector_all(sel, "els => els.map(e => e.textContent)")  # type: ignore[attr-defined]  # noqa: E731
    assert texts("#joints .name") == names
    assert page.eval_on_selector_all("#joints input[type=range]", "els => els.map(e => e.getAttribute('aria-label'))") == names  # type: ignore[attr-defined]
    assert texts("#jacobian tr:first-child th")[1:] == names
    assert page.eval_on_selector_all("#jacobian tr:first-child th", "els => els.map(e => e.title)")[1:] == names  # type: ignore[attr-defined]
    assert texts("#torques th") == names
    assert texts("#map-x option") == names
    assert page.text_content("#tip-name") == TIP  # type: ignore[attr-defined]
    assert page.inner_text("#robot option:checked").startswith(IMG)  # type: ignore[attr-defined]
    assert page.is_visible("#joints .name")  # type: ignore[attr-defined]
    assert page.inner_text("#torques th") == IMG  # type: ignore[attr-defined]  # visible text is the raw name
    np.testing.assert_allclose(
        table(page, "#jacobian"),
        httpx.post(f"{server.url}/robots/{robot['id']}/jacobian", json={"q": [0.3, -0.2]}).json()["jacobian"],
        atol=6e-5,
    )
    assert_inert(page)


def test_error_texts_show_their_markup_literally(page: object) -> None:
    bad = quoteattr(IMG.replace("__xss=1", "__xss=3"))
    urdf = f'<robot name="dup"><link name="base"/><link name={bad}/><link name={bad}/></robot>'
    page.click("#load summary")  # type: ignore[attr-defined]
    page.set_input_files("#urdf-file", files=[{"name": "dup.urdf", "mimeType": "application/xml", "buffer": urdf.encode()}])  # type: ignore[attr-defined]
    page.wait_for_selector("#load-status .error")  # type: ignore[attr-defined]
    assert page.inner_text("#load-status") == f"urdf: duplicate link name '{IMG.replace('__xss=1', '__xss=3')}'"  # type: ignore[attr-defined]
    assert_inert(page)
    page.fill("#dh-text", '{"name": "x", "convention": "<i>tag</i>", "links": [{"type": "revolute", "a": 1, "alpha": 0}]}')  # type: ignore[attr-defined]
    page.click("#dh-load")  # type: ignore[attr-defined]
    page.wait_for_function("() => document.querySelector('#load-status').textContent.includes('convention')")  # type: ignore[attr-defined]
    assert "(got '<i>tag</i>')" in page.inner_text("#load-status")  # type: ignore[attr-defined]
    assert_inert(page)


# ---------------------------------------------------------------- the API token (KINSERVE_API_TOKEN)
TOKEN = "s3cret-token"


@pytest.fixture(scope="module")
def protected_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    env = {"KINSERVE_API_TOKEN": TOKEN, "KINSERVE_PROTECT_COMPUTE": "true"}
    with live_server(tmp_path_factory.mktemp("web-token-data"), env=env) as s:
        yield s


def answer_token(page: object, token: str, expect: str) -> None:
    page.wait_for_selector("#token-dialog[open]")  # type: ignore[attr-defined]
    assert expect in page.inner_text("#token-message")  # type: ignore[attr-defined]
    page.fill("#token-input", token)  # type: ignore[attr-defined]
    page.click("#token-ok")  # type: ignore[attr-defined]


def test_the_page_asks_for_the_token_and_asks_again_when_refused(browser: object, protected_server: LiveServer) -> None:
    url = protected_server.url
    assert httpx.get(f"{url}/robots/catalog").status_code == 401
    page = browser.new_page(viewport={"width": 1366, "height": 900})  # type: ignore[attr-defined]
    errors: list[str] = []
    watch(page, errors, http_errors=False)  # the 401s are the point
    page.goto(url + "/?robot=puma560")
    # cancelled: the service's 401 message shows, nothing else happens
    page.wait_for_selector("#token-dialog[open]")
    page.click("#token-dialog button[value=cancel]")
    page.wait_for_selector("#conditioning .error")
    assert "Authorization: Bearer" in page.inner_text("#conditioning")
    # a reload asks again; a wrong token is asked for again; the right one makes the page work
    page.reload()
    answer_token(page, "wrong", "needs an API token")
    page.wait_for_function("() => document.querySelector('#token-message').textContent.includes('refused')")
    answer_token(page, TOKEN, "refused")
    page.wait_for_selector("#jacobian tr")
    assert page.evaluate("sessionStorage.getItem('kinserve-token')") == TOKEN
    assert not page.is_visible("#token-dialog")
    select_robot(page, "puma560")
    q = [0.3, 0.6, -0.4, 0.2, 0.7, -0.1]
    set_q(page, q)
    auth = {"authorization": f"Bearer {TOKEN}"}
    expected = httpx.post(f"{url}/robots/puma560/jacobian", json={"q": q}, headers=auth).json()["jacobian"]
    np.testing.assert_allclose(table(page, "#jacobian"), expected, atol=6e-5)
    # writes work with the same token
    page.click("#load summary")
    page.click("#dh-load")
    page.wait_for_function("() => (document.body.dataset.robot || '').startsWith('dh-')")
    # a later 401 (the token changed under the page) asks again, and the answer resumes the update
    page.evaluate("sessionStorage.setItem('kinserve-token', 'stale')")
    page.click("#zero")
    answer_token(page, TOKEN, "refused")
    set_q(page, [0.0, 0.0])
    np.testing.assert_allclose(table(page, "#jacobian")[:, 0], [0, 2, 0, 0, 0, 1], atol=1e-4)
    # a reload keeps the token of this tab: no question
    page.reload()
    page.wait_for_selector("#jacobian tr")
    assert not page.is_visible("#token-dialog")
    assert not errors, errors
    page.close()


def test_the_robot_menu_lists_loaded_robots_from_every_page(browser: object, tmp_path: Path) -> None:
    """With KINSERVE_LIST_PAGE_BYTES at its least (4 KiB), each page of GET /robots holds one 30-joint DH robot:
    the menu's "loaded" group still lists all four, following the Link headers."""
    links = [{"a": 0.1, "alpha": 0.3}] * 30
    with live_server(tmp_path / "data", env={"KINSERVE_LIST_PAGE_BYTES": "4096"}) as srv:
        with httpx.Client(base_url=srv.url) as http:
            ids = sorted(http.post("/robots", json={"dh": {"name": f"arm{i}", "links": links}}).json()["id"] for i in range(4))
            assert "link" in http.get("/robots").headers
        page = browser.new_page()  # type: ignore[attr-defined]
        errors: list[str] = []
        watch(page, errors)
        page.goto(srv.url + "/?robot=puma560")
        page.wait_for_selector("#jacobian tr")
        listed = page.eval_on_selector_all("#robot optgroup[label=loaded] option", "os => os.map(o => o.value)")
        page.close()
    assert listed == ids and not errors, (listed, errors)


def test_named_poses_are_buttons_that_set_the_joints(page: object, server: LiveServer) -> None:
    """panda_arm's SRDF names one pose, "default": its button sets the arm to it (the Jacobian the page shows is
    the service's at that pose); a robot without named poses has no such buttons."""
    select_robot(page, "panda_arm")
    poses = httpx.get(f"{server.url}/robots/panda_arm").json()["named_poses"]
    assert page.eval_on_selector_all("#named-poses button", "bs => bs.map(b => b.dataset.pose)") == list(poses) == ["default"]  # type: ignore[attr-defined]
    set_q(page, [0.1, 0.2, 0.1, -1.0, 0.1, 1.0, 0.2])
    page.click("#named-poses button[data-pose=default]")  # type: ignore[attr-defined]
    q = [poses["default"][f"panda_joint{k}"] for k in range(1, 8)]
    page.wait_for_function(  # type: ignore[attr-defined]
        "q => JSON.stringify(JSON.parse(document.querySelector('#jacobian').dataset.q).map(x => +x.toFixed(6))) === JSON.stringify(q.map(x => +x.toFixed(6)))",
        arg=q,
    )
    expected = httpx.post(f"{server.url}/robots/panda_arm/jacobian", json={"q": q}).json()["jacobian"]
    np.testing.assert_allclose(table(page, "#jacobian"), expected, atol=6e-5)
    select_robot(page, "puma560")
    assert page.eval_on_selector_all("#named-poses button", "bs => bs.length") == 0  # type: ignore[attr-defined]
