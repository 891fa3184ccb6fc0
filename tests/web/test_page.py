"""The page at `/` in a real headless Chromium (Debian's, driven by Playwright).

Skipped where /usr/bin/chromium or Playwright is missing, unless
KINSERVE_REQUIRE_BROWSER=1 (as in .ci/run), which turns the skip into a failure.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from ..live import LiveServer, live_server

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = Path(__file__).parent / "artifacts"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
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


@pytest.fixture
def page(browser: object, server: LiveServer) -> Iterator[object]:
    page = browser.new_page(viewport={"width": 1366, "height": 900})  # type: ignore[attr-defined]
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(server.url + "/")
    page.wait_for_selector("#jacobian tr")
    yield page
    assert not errors, errors
    page.close()


def set_q(page: object, q: list[float]) -> None:
    """Move every slider as a person would (value + input event), then wait for the panels to follow."""
    before = page.evaluate("document.body.dataset.updated")  # type: ignore[attr-defined]
    page.evaluate(  # type: ignore[attr-defined]
        """q => document.querySelectorAll('#joints input').forEach((s, k) => {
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
    assert "loaded planar2" in page.inner_text("#load-status")  # type: ignore[attr-defined]
    set_q(page, [0.0, 0.0])
    np.testing.assert_allclose(table(page, "#jacobian")[:, 0], [0, 2, 0, 0, 0, 1], atol=1e-4)
