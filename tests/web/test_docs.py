"""/docs (Swagger UI) and /redoc (ReDoc) in a real headless Chromium with no internet: every request that is not
to the loopback server is aborted, so the pages must render, and "Try it out" must work, from the packaged assets.

Skipped like tests/web/test_page.py where Chromium or Playwright is missing (a failure with KINSERVE_REQUIRE_BROWSER=1).
"""

from __future__ import annotations

from collections.abc import Iterator
from urllib.parse import urlsplit

import httpx
import pytest

from ..live import LiveServer
from .test_page import browser, server  # noqa: F401  (module fixtures: one server, one browser)


def operations(live: LiveServer) -> int:
    """How many operations the served OpenAPI document has (tests/api/test_openapi.py names them)."""
    paths = httpx.get(live.url + "/openapi.json").json()["paths"]
    return sum(1 for methods in paths.values() for method in methods if method in ("get", "post", "put", "delete", "patch"))
LOOPBACK = {"127.0.0.1", "localhost", "[::1]", "::1"}
REDOC_LOGO = "logo-mini.svg"  # ReDoc's footer logo is a CDN image: the policy refuses it and ReDoc hides it


@pytest.fixture
def offline_page(browser: object) -> Iterator[tuple[object, list[str], list[str]]]:  # noqa: F811
    """A page whose requests beyond the loopback server are aborted (and recorded), with its script errors and
    Content-Security-Policy violations."""
    page = browser.new_page(viewport={"width": 1366, "height": 900})  # type: ignore[attr-defined]
    errors: list[str] = []
    outside: list[str] = []

    def only_loopback(route: object) -> None:
        url = route.request.url  # type: ignore[attr-defined]
        if urlsplit(url).hostname in LOOPBACK:
            route.continue_()  # type: ignore[attr-defined]
        else:
            outside.append(url)
            route.abort()  # type: ignore[attr-defined]

    page.route("**/*", only_loopback)  # type: ignore[attr-defined]
    page.on("pageerror", lambda e: errors.append(str(e)))  # type: ignore[attr-defined]
    page.on(  # type: ignore[attr-defined]
        "console",
        lambda m: errors.append(m.text) if "Content Security Policy" in m.text and REDOC_LOGO not in m.text else None,
    )
    yield page, errors, outside
    page.close()  # type: ignore[attr-defined]


def test_swagger_ui_renders_and_try_it_out_executes_the_jacobian_example(
    offline_page: tuple[object, list[str], list[str]], server: LiveServer  # noqa: F811
) -> None:
    page, errors, outside = offline_page
    page.goto(server.url + "/docs")  # type: ignore[attr-defined]
    page.wait_for_function(f"() => document.querySelectorAll('.opblock').length === {operations(server)}")  # type: ignore[attr-defined]
    assert "Jacobian of a frame or tool point" in page.inner_text("#operations-kinematics-jacobian")  # type: ignore[attr-defined]
    block = "#operations-kinematics-jacobian"
    page.click(f"{block} .opblock-summary-control")  # type: ignore[attr-defined]
    page.click(f"{block} .try-out__btn")  # type: ignore[attr-defined]
    assert page.input_value(f"{block} tr[data-param-name='robot_id'] input") == "ur5"  # type: ignore[attr-defined]
    body = page.input_value(f"{block} textarea.body-param__text")  # type: ignore[attr-defined]
    assert '"q"' in body and "0.1" in body  # the first named example, not a generated `"frame": "string"`
    page.click(f"{block} .execute")  # type: ignore[attr-defined]
    status = page.wait_for_selector(f"{block} .live-responses-table tbody td.response-col_status")  # type: ignore[attr-defined]
    assert status.inner_text().strip().startswith("200"), status.inner_text()
    answer = page.inner_text(f"{block} .live-responses-table tbody td.response-col_description")  # type: ignore[attr-defined]
    assert '"jacobian"' in answer and '"shoulder_pan_joint"' in answer
    assert not errors, errors
    assert not outside, outside


def test_redoc_renders_every_operation(offline_page: tuple[object, list[str], list[str]], server: LiveServer) -> None:  # noqa: F811
    page, errors, outside = offline_page
    page.goto(server.url + "/redoc")  # type: ignore[attr-defined]
    page.wait_for_selector("[data-section-id='operation/jacobian']")  # type: ignore[attr-defined]
    sections = page.eval_on_selector_all("[data-section-id^='operation/']", "els => els.length")  # type: ignore[attr-defined]
    assert sections == operations(server)
    text = page.inner_text("[data-section-id='operation/jacobian']")  # type: ignore[attr-defined]
    assert "LOCAL_WORLD_ALIGNED" in text and "jacob0" in text
    assert not errors, errors
    assert all(REDOC_LOGO in url for url in outside), outside  # nothing else tried to leave the machine
