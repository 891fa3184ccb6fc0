"""The page's 3D view and its layout in a real headless Chromium (WebGL on SwiftShader): meshes, tip axes, the IK
gizmo, the rows of J for arms with fewer than six joints, and screenshots at 1366×768 and 1920×1080.

Skipped like tests/web/test_page.py where Chromium or Playwright is missing (a failure with KINSERVE_REQUIRE_BROWSER=1).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from typing import Any
from urllib.parse import urlsplit

import httpx
import numpy as np
import pytest

from app.registry.catalog import catalog
from app.registry.visual import mesh_files

from ..live import LiveServer
from .test_page import ARTIFACTS, browser, server, set_q, watch  # noqa: F401  (module fixtures: one server, one browser)

SIZES = [(1366, 768), (1920, 1080)]
DH_TABLE = {  # a spatial three-joint DH arm, loaded from the page like a user's table
    "name": "rrr-spatial",
    "convention": "standard",
    "links": [
        {"type": "revolute", "d": 0.4, "a": 0.0, "alpha": 1.5708},
        {"type": "revolute", "a": 0.5, "alpha": 0.0},
        {"type": "revolute", "a": 0.4, "alpha": 0.0},
    ],
}


class Page:
    """A page with its console errors, opened at one robot, with the debug hook's numbers at hand."""

    def __init__(self, context: Any, server: LiveServer, query: str, size: tuple[int, int], offline: bool) -> None:  # noqa: F811
        self.server = server
        self.errors: list[str] = []
        self.page = context.new_page()
        self.page.set_viewport_size({"width": size[0], "height": size[1]})
        watch(self.page, self.errors)
        self.outside: list[str] = []  # requests beyond the loopback server: aborted, and a failure (the page is offline)
        if offline:  # (Playwright's routing turns the HTTP cache off, so only where it is the point)
            self.page.route("**/*", self._only_loopback)
        self.page.goto(f"{server.url}/?robot={query}")
        self.page.wait_for_function("() => document.body.dataset.updated !== undefined")

    def _only_loopback(self, route: Any) -> None:
        if urlsplit(route.request.url).hostname == "127.0.0.1":
            route.continue_()
        else:
            self.outside.append(route.request.url)
            route.abort()

    def hook(self, expression: str, arg: Any = None) -> Any:
        return self.page.evaluate(f"a => window.kinserveDebug.{expression}", arg)

    def wait_meshes(self) -> None:
        self.page.wait_for_function(
            "() => window.kinserveDebug.meshesPending() === 0 && window.kinserveDebug.meshFiles() > 0", timeout=30_000
        )

    def fk(self, q: list[float], frames: Any = None) -> dict[str, Any]:
        robot = self.page.evaluate("document.body.dataset.robot")
        body: dict[str, Any] = {"q": q} if frames is None else {"q": q, "frames": frames}
        return httpx.post(f"{self.server.url}/robots/{robot}/fk", json=body).json()["poses"]  # type: ignore[no-any-return]

    def no_horizontal_scroll(self) -> None:
        widths = self.page.evaluate("[document.documentElement.scrollWidth, document.documentElement.clientWidth]")
        assert widths[0] <= widths[1], widths

    def shoot(self, name: str) -> None:
        """A viewport screenshot (JPEG: a few tens of kB) to ARTIFACTS (see test_page)."""
        ARTIFACTS.mkdir(exist_ok=True)
        self.page.wait_for_timeout(150)  # one more animation frame drawn
        path = ARTIFACTS / f"{name}.jpg"
        self.page.screenshot(path=str(path), type="jpeg", quality=70)
        assert path.stat().st_size > 8_000  # not a blank page

    def close(self) -> None:
        self.page.close()
        assert not self.errors, self.errors
        assert not self.outside, self.outside


@pytest.fixture(scope="module")
def context(browser: Any) -> Iterator[Any]:  # noqa: F811
    """One browser context for these tests: the vendored modules and meshes are fetched once (HTTP cache)."""
    context = browser.new_context()
    yield context
    context.close()


@pytest.fixture
def opened(context: Any, server: LiveServer) -> Iterator[Any]:  # noqa: F811
    pages: list[Page] = []

    def open_page(query: str, size: tuple[int, int] = SIZES[0], offline: bool = False) -> Page:
        pages.append(Page(context, server, query, size, offline))
        return pages[-1]

    yield open_page
    for p in pages:
        p.close()


def assert_tip_axes_at_fk(p: Page, tip: str) -> None:
    q = p.hook("q()")
    expected = np.array(p.fk(q, [tip])[tip]["matrix"])
    np.testing.assert_allclose(np.array(p.hook("tipMatrix()")), expected, atol=1e-6)


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_urdf_robot_meshes_tip_axes_and_screenshots(opened: Any, robot: str) -> None:
    p = opened(robot, offline=True)  # everything, meshes included, from the service itself
    p.wait_meshes()
    visuals = ET.parse(catalog()[robot].path).getroot().findall(".//visual/geometry/mesh")
    assert {v.get("filename", "").removeprefix("package://") for v in visuals} == set(mesh_files(robot))
    assert p.hook("meshFiles()") == len(visuals)  # every visual mesh of the URDF loaded (panda: one file, two fingers)
    assert p.hook("meshes()") >= len(visuals)  # a COLLADA file may hold several meshes
    assert p.hook("meshErrors()") == []
    summary = httpx.get(f"{p.server.url}/robots/{robot}").json()
    np.testing.assert_allclose(p.hook("q()"), summary["opening_q"])
    assert_tip_axes_at_fk(p, summary["tip_frame"])
    # the meshes ride on the link frames /fk gives
    link = "wrist_3_link" if robot == "ur5" else "panda_link7"
    np.testing.assert_allclose(np.array(p.hook("linkMatrix(a)", link)), np.array(p.fk(p.hook("q()"), [link])[link]["matrix"]), atol=1e-6)
    assert p.hook("ellipsoid()")["kind"] == "ellipsoid"
    assert not p.page.is_visible("#warning")  # the opening pose is not singular
    for size in SIZES:
        p.page.set_viewport_size({"width": size[0], "height": size[1]})
        p.no_horizontal_scroll()
        p.shoot(f"{robot}-{size[0]}x{size[1]}")


def drag(p: Page, start: dict[str, float], dx: float, dy: float) -> None:
    before = p.page.evaluate("document.body.dataset.ik || '0'")
    p.page.mouse.move(start["x"], start["y"])
    p.page.mouse.down()
    for k in range(1, 9):
        p.page.mouse.move(start["x"] + dx * k / 8, start["y"] + dy * k / 8)
        p.page.wait_for_timeout(30)
    p.page.mouse.up()
    p.page.wait_for_function("b => document.body.dataset.ik !== b", arg=before)
    p.page.wait_for_function("() => window.kinserveDebug.ikIdle()")  # the answer to the last target is in


def test_dragging_the_gizmo_solves_ik_and_the_tip_follows_within_a_millimetre(opened: Any) -> None:
    p = opened("ur5")
    q0 = p.hook("q()")
    tip0 = np.array(p.hook("tipMatrix()"))
    start = p.hook("toClient(a)", tip0[:3, 3].tolist())  # the gizmo's centre handle: moves in the view plane
    drag(p, start, -30, 20)  # towards the base: within reach
    p.page.wait_for_function("() => !window.kinserveDebug.dragging()")
    last = p.hook("ik()")
    assert last is not None and last["success"], last
    target = np.array(p.hook("target()")["translation"])
    assert np.linalg.norm(target - tip0[:3, 3]) > 0.02  # the drag moved the target by centimetres
    p.page.wait_for_function(  # the panels follow the IK answer
        "q => JSON.stringify(JSON.parse(document.querySelector('#jacobian').dataset.q)) === JSON.stringify(q)", arg=last["q"]
    )
    q1 = p.hook("q()")
    assert np.max(np.abs(np.array(q1) - np.array(q0))) > 1e-3  # the joints moved
    pose = np.array(p.fk(q1)["tool0"]["matrix"])
    assert np.linalg.norm(pose[:3, 3] - target) < 1e-3  # the tip reached the drag target
    np.testing.assert_allclose(pose[:3, :3], tip0[:3, :3], atol=1e-3)  # full-pose IK: the orientation kept
    assert_tip_axes_at_fk(p, "tool0")
    assert not p.hook("ghost()")
    # a target far out of reach: a ghost, the reason, and the arm stays
    q_before = p.hook("q()")
    start = p.hook("toClient(a)", np.array(p.hook("tipMatrix()"))[:3, 3].tolist())
    drag(p, start, 420, -300)
    last = p.hook("ik()")
    assert not last["success"] and p.hook("ghost()")
    assert "cannot be reached" in p.page.inner_text("#ik-status") and last["reason"] in p.page.inner_text("#ik-status")
    np.testing.assert_allclose(p.hook("q()"), q_before)


def test_planar_arm_rows_ellipse_manipulability_and_screenshots(opened: Any) -> None:
    p = opened("planar2")
    assert p.hook("rows()") == ["vx", "vy"]
    boxes = p.page.eval_on_selector_all("#rows input", "els => els.map(e => [e.value, e.checked, e.disabled])")
    assert boxes == [["vx", True, False], ["vy", True, False], ["vz", False, True], ["wx", False, True], ["wy", False, True], ["wz", False, False]]
    assert p.page.inner_text("#rows").split() == ["vx", "vy", "vz", "wx", "wy", "wz"]  # the rows named on screen
    q = [0.3, 1.1]
    set_q(p.page, q)
    w = float(p.page.inner_text("#manipulability"))
    assert w == pytest.approx(abs(np.sin(q[1])), abs=2e-6)  # planar2 (a₁ = a₂ = 1 m): w = |sin q₂|
    assert not p.page.is_visible("#warning")
    ellipse = p.hook("ellipsoid()")
    assert ellipse["kind"] == "ellipse" and len(ellipse["radii"]) == 2 and min(ellipse["radii"]) > 0.1
    assert p.page.is_checked("#position-only")  # two joints cannot also set the yaw
    # the map: non-zero, no false singularity message, axis ticks in degrees
    p.page.check("#degrees")
    p.page.click("#map-draw")
    p.page.wait_for_selector("#map[data-rendered='961']")
    legend = p.page.inner_text("#map-legend")
    assert "singular" not in legend.replace("near singular", "") and "rows vx, vy" in legend
    # the number box: 30° typed in
    p.page.fill("#joints .joint:nth-child(2) input.value", "30")
    p.page.press("#joints .joint:nth-child(2) input.value", "Enter")
    p.page.wait_for_function("() => Math.abs(window.kinserveDebug.q()[1] - Math.PI / 6) < 1e-9")
    assert p.page.inner_text("#joints .joint:nth-child(2) .unit") == "°"
    # a third row for two joints: w = 0 by definition, said so, and no singularity banner
    p.page.check("#rows input[value=wz]")
    p.page.wait_for_function("() => document.querySelector('#rows-note').textContent.includes('3 rows but 2 joints')")
    assert float(p.page.inner_text("#manipulability")) == 0.0
    assert not p.page.is_visible("#warning")
    p.page.uncheck("#rows input[value=wz]")
    p.page.wait_for_function("() => document.querySelector('#rows-note').textContent.startsWith('Analysing vx, vy')")
    p.page.click("#map-draw")
    p.page.wait_for_selector("#map[data-rendered='961']")
    assert_tip_axes_at_fk(p, "tool")
    for size in SIZES:
        p.page.set_viewport_size({"width": size[0], "height": size[1]})
        p.no_horizontal_scroll()
        p.shoot(f"planar2-{size[0]}x{size[1]}")


def test_a_dh_table_loaded_from_the_page_draws_as_capsules(opened: Any) -> None:
    p = opened("puma560")
    p.page.click("#load summary")
    p.page.fill("#dh-text", json.dumps(DH_TABLE))
    p.page.click("#dh-load")
    p.page.wait_for_function("() => (document.body.dataset.robot || '').startsWith('dh-')")
    p.page.wait_for_function("() => document.querySelector('#load-status').textContent.includes('rrr-spatial')")
    p.page.click("#load summary")  # close the box
    robot = p.page.evaluate("document.body.dataset.robot")
    assert httpx.get(f"{p.server.url}/robots/{robot}/urdf").status_code == 404  # no meshes for a DH table
    assert p.hook("meshes()") == 0 and p.hook("linkMatrix(a)", "link2") is not None
    set_q(p.page, [0.4, 0.7, -1.1])
    assert_tip_axes_at_fk(p, "tool")
    link3 = np.array(p.fk([0.4, 0.7, -1.1], ["link3"])["link3"]["matrix"])
    np.testing.assert_allclose(np.array(p.hook("linkMatrix(a)", "link3")), link3, atol=1e-6)
    assert p.hook("rows()") == ["vx", "vy", "vz"]
    for size in SIZES:
        p.page.set_viewport_size({"width": size[0], "height": size[1]})
        p.no_horizontal_scroll()
        p.shoot(f"dh-{size[0]}x{size[1]}")


@pytest.mark.parametrize("robot", ["baxter", "pr2"])
def test_many_joints_fit_a_1366_window(opened: Any, robot: str) -> None:
    """Arms with many joints (the Jacobian's columns scroll inside their panel, not the page)."""
    p = opened(f"{robot}&meshes=0")  # the layout is the point here (baxter's meshes take seconds to parse)
    p.page.wait_for_selector("#jacobian tr")
    tip = httpx.get(f"{p.server.url}/robots/{robot}").json()["tip_frame"]
    assert p.hook("meshes()") == 0 and p.hook("linkMatrix(a)", tip) is not None  # frames and capsules instead
    assert_tip_axes_at_fk(p, tip)
    p.no_horizontal_scroll()
    scroll = p.page.eval_on_selector(".jacobian-scroll", "e => [e.scrollWidth, e.clientWidth]")
    assert scroll[0] > scroll[1]  # the table is wider than its panel, and scrolls there


@pytest.mark.parametrize("robot", ["go1", "tiago"])
def test_a_built_in_whose_meshes_are_not_shipped_draws_its_link_frames(opened: Any, robot: str) -> None:
    """Only the curated arms' meshes are shipped (tests/registry/test_visual.py): the other built-ins open with the
    meshes box disabled and capsules on their link frames; no mesh is asked for and nothing fails (Page.close
    asserts no console error). tiago: 48 joints in a 1366 window."""
    p = opened(robot)
    p.page.wait_for_selector("#jacobian tr")
    summary = httpx.get(f"{p.server.url}/robots/{robot}").json()
    assert summary["has_meshes"] is False and p.page.is_disabled("#meshes")
    assert p.hook("meshes()") == 0 and p.hook("meshFiles()") == 0
    assert p.hook("linkMatrix(a)", summary["tip_frame"]) is not None
    assert_tip_axes_at_fk(p, summary["tip_frame"])
    p.no_horizontal_scroll()
    p.shoot(f"no-meshes-{robot}")


def test_links_in_collision_are_drawn_red_and_the_closest_pair_is_shown(opened: Any) -> None:
    p = opened("panda")
    p.wait_meshes()
    folded = [0.0, 0.3, 0.0, -3.0, 0.0, 0.5, 0.0, 0.0]  # the forearm folded back onto the shoulder
    set_q(p.page, folded)
    p.page.wait_for_function("() => document.querySelector('#collision-status').dataset.inCollision === 'true'")
    hits = httpx.post(f"{p.server.url}/robots/panda/collisions", json={"q": folded}).json()
    assert hits["in_collision"] and p.hook("colliding()") == sorted({n for pair in hits["pairs"] for n in (pair["a"], pair["b"])})
    assert "panda_link1 – panda_link6" in p.page.inner_text("#collision-status")
    set_q(p.page, [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02])
    p.page.wait_for_function("() => document.querySelector('#collision-status').dataset.inCollision === 'false'")
    assert p.hook("colliding()") == [] and "closest" in p.page.inner_text("#collision-status")
    assert p.errors == []


@pytest.mark.parametrize("layout", ["erd", "relative"])
def test_an_uploaded_package_is_drawn_with_its_own_meshes(opened: Any, server: LiveServer, layout: str) -> None:  # noqa: F811
    from ..packages import panda, zip_bytes

    files = panda(layout)
    r = httpx.post(f"{server.url}/robots/package", files={"file": ("panda.zip", zip_bytes(files))}, timeout=60)
    assert r.status_code in (200, 201), r.text
    robot = r.json()
    assert robot["has_meshes"]
    p = opened(robot["id"])
    p.wait_meshes()
    urdf = next(data for name, data in files.items() if name.endswith(".urdf"))
    visuals = ET.fromstring(urdf).findall(".//visual/geometry/mesh")  # one load each (panda: one file, two fingers)
    assert p.hook("meshFiles()") == len(visuals) and p.hook("meshErrors()") == []
    assert p.errors == []


def green_pixels(p: Page) -> int:
    """Pixels of the 3D view tinted by the collision shapes' translucent green (green well above red and blue)."""
    import io

    from PIL import Image

    p.page.wait_for_timeout(150)  # one more animation frame drawn
    rgb = np.asarray(Image.open(io.BytesIO(p.page.locator("#view").screenshot())).convert("RGB")).astype(int)
    return int(np.count_nonzero((rgb[..., 1] > rgb[..., 0] + 40) & (rgb[..., 1] > rgb[..., 2] + 20)))


@pytest.mark.parametrize("robot", ["panda", "puma560"])
def test_the_collision_geometry_toggle_draws_each_shape_at_its_link_and_hides_it_again(opened: Any, robot: str) -> None:
    p = opened(robot, offline=True)  # the shapes and their meshes come from the service itself
    if robot == "panda":
        p.wait_meshes()
    off = green_pixels(p)
    p.page.check("#collision-geometry")
    p.page.wait_for_function(
        "() => document.body.dataset.collisionGeometry === 'shown' && window.kinserveDebug.meshesPending() === 0", timeout=30_000
    )
    geometry = httpx.get(f"{p.server.url}/robots/{robot}/collision-geometry").json()
    drawn = p.hook("collisionShapes()")
    assert [d["link"] for d in drawn] == [s["link"] for s in geometry["shapes"]]
    assert all(d["visible"] and d["parts"] == 1 for d in drawn)  # every shape drawn: a primitive, or its mesh loaded
    meshes = sum(s["kind"] == "mesh" for s in geometry["shapes"])
    assert p.hook("collisionMeshFiles()") == meshes == (9 if robot == "panda" else 0) and p.hook("meshErrors()") == []
    poses = p.fk(p.hook("q()"), "all")
    for d, shape in zip(drawn, geometry["shapes"], strict=True):  # ᵂT_link(q)·placement, as /collisions places it
        expected = np.array(poses[shape["link"]]["matrix"]) @ np.array(shape["placement"]["matrix"])
        np.testing.assert_allclose(np.array(d["matrix"]), expected, atol=1e-6)
    on = green_pixels(p)
    p.shoot(f"collision-geometry-{robot}")
    assert on > off + 2_000, (off, on)  # the translucent shapes are on the screen
    p.page.uncheck("#collision-geometry")
    p.page.wait_for_function("() => document.body.dataset.collisionGeometry === 'hidden'")
    assert not any(d["visible"] for d in p.hook("collisionShapes()"))
    assert green_pixels(p) < off + 200  # and gone again
