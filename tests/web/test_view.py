"""The page's 3D view and its layout in a real headless Chromium (WebGL on SwiftShader): meshes, tip axes, the IK
gizmo and its pick radius, the ellipsoid, the rows of J for arms with fewer than six joints, the manipulability
map's default joints, the tip pose table, the "Load a robot…" popover, and screenshots at 1366×768 and 1920×1080.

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
ROWS = ["vx", "vy", "vz", "wx", "wy", "wz"]  # the rows of J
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
    assert p.hook("ellipsoid()")["kind"] == "none"  # off at first (test_the_ellipsoid_starts_off_…)
    assert not p.page.is_visible("#warning")  # the opening pose is not singular
    for size in SIZES:
        p.page.set_viewport_size({"width": size[0], "height": size[1]})
        p.no_horizontal_scroll()
        p.shoot(f"{robot}-{size[0]}x{size[1]}")


def press_and_move(p: Page, start: dict[str, float], dx: float, dy: float) -> None:
    """A left-button drag from ``start`` by (dx, dy) px, in eight steps."""
    p.page.mouse.move(start["x"], start["y"])
    p.page.mouse.down()
    for k in range(1, 9):
        p.page.mouse.move(start["x"] + dx * k / 8, start["y"] + dy * k / 8)
        p.page.wait_for_timeout(30)
    p.page.mouse.up()


def drag(p: Page, start: dict[str, float], dx: float, dy: float) -> None:
    """A drag of the gizmo, and the IK answers it asked for."""
    before = p.page.evaluate("document.body.dataset.ik || '0'")
    press_and_move(p, start, dx, dy)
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
    p.page.select_option("#ellipsoid-kind", "velocity")
    p.page.wait_for_function("() => window.kinserveDebug.ellipsoid().kind !== 'none'")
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


def tinted_pixels(p: Page, colour: int) -> int:
    """Pixels of the 3D view tinted by a translucent colour (channel 1: the collision shapes' green, 2: the velocity
    ellipsoid's blue): that channel well above the other two."""
    import io

    from PIL import Image

    p.page.wait_for_timeout(150)  # one more animation frame drawn
    rgb = np.asarray(Image.open(io.BytesIO(p.page.locator("#view").screenshot())).convert("RGB")).astype(int)
    a, b = (c for c in range(3) if c != colour)
    return int(np.count_nonzero((rgb[..., colour] > rgb[..., a] + 40) & (rgb[..., colour] > rgb[..., b] + 20)))


@pytest.mark.parametrize("robot", ["panda", "puma560"])
def test_the_collision_geometry_toggle_draws_each_shape_at_its_link_and_hides_it_again(opened: Any, robot: str) -> None:
    p = opened(robot, offline=True)  # the shapes and their meshes come from the service itself
    if robot == "panda":
        p.wait_meshes()
    off = tinted_pixels(p, 1)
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
    # ᵂT_link(q)·placement, as /collisions places it; world matrices follow the next frame drawn, so wait for it
    expected = [np.array(poses[s["link"]]["matrix"]) @ np.array(s["placement"]["matrix"]) for s in geometry["shapes"]]
    for _ in range(100):
        if all(np.allclose(d["matrix"], e, atol=1e-6) for d, e in zip(drawn, expected, strict=True)):
            break
        p.page.wait_for_timeout(100)
        drawn = p.hook("collisionShapes()")
    for d, e in zip(drawn, expected, strict=True):
        np.testing.assert_allclose(np.array(d["matrix"]), e, atol=1e-6)
    on = tinted_pixels(p, 1)
    p.shoot(f"collision-geometry-{robot}")
    assert on > off + 2_000, (off, on)  # the translucent shapes are on the screen
    p.page.uncheck("#collision-geometry")
    p.page.wait_for_function("() => document.body.dataset.collisionGeometry === 'hidden'")
    assert not any(d["visible"] for d in p.hook("collisionShapes()"))
    assert tinted_pixels(p, 1) < off + 200  # and gone again


# ---------------------------------------------------------------- the page, polished: each with a screenshot


def test_the_ellipsoid_starts_off_so_the_wrist_and_the_gizmo_show(opened: Any) -> None:
    """Drawn at the tip, any ellipsoid big enough to be seen around the wrist covers it and the gizmo: the view opens
    without one (the legend says where it is), and the menu draws the service's velocity ellipsoid."""
    p = opened("ur5")
    p.wait_meshes()
    assert p.page.input_value("#ellipsoid-kind") == "none" and p.hook("ellipsoid()")["kind"] == "none"
    assert "velocity or force ellipsoid" in p.page.inner_text("#ellipsoid-legend")
    off = tinted_pixels(p, 2)
    p.shoot("ellipsoid-off-ur5")
    p.page.select_option("#ellipsoid-kind", "velocity")
    p.page.wait_for_function("() => window.kinserveDebug.ellipsoid().kind === 'ellipsoid'")
    answer = httpx.post(f"{p.server.url}/robots/ur5/conditioning", json={"q": p.hook("q()"), "rows": ROWS[:3]}).json()
    np.testing.assert_allclose(p.hook("ellipsoid()")["radii"], answer["ellipsoid"]["radii"], rtol=1e-9)
    assert tinted_pixels(p, 2) > off + 2_000  # the translucent blue body over the wrist
    p.page.select_option("#ellipsoid-kind", "none")
    p.page.wait_for_function("() => window.kinserveDebug.ellipsoid().kind === 'none'")
    assert tinted_pixels(p, 2) < off + 200


def test_the_load_popover_closes_after_a_load_and_stays_open_with_the_error(opened: Any) -> None:
    p = opened("puma560")
    p.page.click("#load summary")
    assert p.page.is_visible(".loadbox")
    p.page.fill("#dh-text", json.dumps({**DH_TABLE, "convention": "sideways"}))
    p.page.click("#dh-load")
    p.page.wait_for_selector("#load-status .error")
    assert p.page.is_visible(".loadbox") and "convention" in p.page.inner_text("#load-status")
    assert p.page.evaluate("document.body.dataset.robot") == "puma560"
    assert [e for e in p.errors if "status of 422" not in e] == []  # Chromium logs the refusal: expected here
    p.errors.clear()
    p.shoot("load-error")
    p.page.fill("#dh-text", json.dumps(DH_TABLE))
    p.page.click("#dh-load")
    p.page.wait_for_function(
        "() => (document.body.dataset.robot || '').startsWith('dh-') && !document.getElementById('load').open"
    )
    assert not p.page.is_visible(".loadbox") and not p.page.is_visible("#load-status")
    assert "loaded rrr-spatial" in p.page.text_content("#load-status")  # there when the popover opens again
    p.shoot("load-closed")


@pytest.mark.parametrize("size", [(1366, 768), (720, 900), (360, 780)])
def test_every_pose_value_lies_inside_its_table(opened: Any, size: tuple[int, int]) -> None:
    """The tip pose: a column per quantity (xyz, rpy, quaternion) and a row per component, every row as wide as the
    others; each cell inside the table and showing its whole number, the table inside its panel (no scrolling)."""
    p = opened("ur5&meshes=0", size=size)
    for degrees in (False, True):
        p.page.set_checked("#degrees", degrees)
        p.page.wait_for_function("d => document.querySelector('#pose th:nth-child(3)').textContent.includes(d)", arg="°" if degrees else "rad")
        layout = p.page.evaluate(
            """() => {
                const box = (e) => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; };
                const table = document.getElementById('pose');
                return {
                    table: box(table), panel: box(table.closest('.panel')),
                    scroll: [table.parentElement.scrollWidth, table.parentElement.clientWidth],
                    rows: [...table.rows].map((tr) => [...tr.cells].map((c) => ({ box: box(c), text: c.textContent, fits: c.scrollWidth <= c.clientWidth }))),
                };
            }"""
        )
        left, top, right, bottom = layout["table"]
        assert layout["panel"][0] <= left and right <= layout["panel"][2], layout  # the table inside its panel
        assert layout["scroll"][0] <= layout["scroll"][1], layout  # nothing to scroll to
        assert [len(row) for row in layout["rows"]] == [4] * 5  # a heading row and x, y, z, w: four cells each
        for cell in (c for row in layout["rows"] for c in row):
            cl, ct, cr, cb = cell["box"]
            assert left - 0.5 <= cl and cr <= right + 0.5 and top - 0.5 <= ct and cb <= bottom + 0.5, (cell, layout["table"])
            assert cell["fits"], cell
        quaternion = [row[3]["text"] for row in layout["rows"][1:]]
        expected = httpx.post(f"{p.server.url}/robots/ur5/jacobian", json={"q": p.hook("q()")}).json()["pose"]["quaternion"]
        np.testing.assert_allclose([float(x) for x in quaternion], expected, atol=6e-5)
    p.page.locator("#pose").scroll_into_view_if_needed()
    p.shoot(f"pose-{size[0]}x{size[1]}")


def manipulability(J: np.ndarray) -> float:
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_the_map_opens_on_the_two_joints_that_change_w_most(opened: Any, robot: str) -> None:
    """The map's default pair: the two joints with the largest |∂w/∂qᵢ| at the current q, here by central differences
    of w = √det(J·Jᵀ) over the rows analysed, from the service's /jacobian (a batch of q ± h·eᵢ); a pair picked by
    hand stays when q moves."""
    p = opened(f"{robot}&meshes=0")
    url = f"{p.server.url}/robots/{p.page.evaluate('document.body.dataset.robot')}"

    def expected_pair(q: list[float]) -> list[int]:
        rows = [ROWS.index(r) for r in p.hook("rows()")]
        h, n = 1e-5, len(q)
        qs = [(np.array(q) + s * h * np.eye(n)[i]).tolist() for i in range(n) for s in (1, -1)]
        jacobians = httpx.post(f"{url}/jacobian", json={"qs": qs}, timeout=30).json()["jacobian"]
        w = [manipulability(np.array(J)[rows]) for J in jacobians]
        slope = np.abs([(w[2 * i] - w[2 * i + 1]) / (2 * h) for i in range(n)])
        order = np.argsort(-slope, kind="stable")
        assert slope[order[1]] > 1.5 * slope[order[2]], slope  # a clear pair to pick
        return sorted(int(k) for k in order[:2])

    pair = expected_pair(p.hook("q()"))
    assert pair != [0, 1]  # the first two joints (the old default) are not the pair here
    shown = lambda: [int(p.page.input_value("#map-x")), int(p.page.input_value("#map-y"))]  # noqa: E731
    assert shown() == pair, (shown(), pair)
    p.page.click("#map-draw")
    p.page.wait_for_selector("#map[data-rendered='961']")
    names = [j["name"] for j in httpx.get(url).json()["joints"]]
    assert f"x: {names[pair[0]]}, y: {names[pair[1]]}" in p.page.inner_text("#map-legend")
    p.page.locator("#map").scroll_into_view_if_needed()
    p.shoot(f"map-default-{robot}")
    if robot == "ur5":  # picked by hand: kept wherever q goes
        p.page.select_option("#map-x", "0")
        q = [0.3, -1.2, 1.4, -0.9, 1.1, 0.2]
        set_q(p.page, q)
        assert shown() == [0, pair[1]]


def gizmo_arrow(p: Page, room: float) -> tuple[dict[str, float], dict[str, float], float]:
    """Of the gizmo's six translate arrows, the one most across the line of sight with ``room`` px of the view past
    its end: the client points of its start (the tip) and its end, and how far past its end, on the screen, the
    invisible handle it is picked by reaches (px).

    three.js's TransformControls scales its handles by factor·size/4, factor = (distance to the camera) ·
    min(1.9·tan(fov/2)/zoom, 7); an arrow and the pyramid picking it end 0.6 of that from the centre, the pyramid's
    square base 0.2 across, which the perspective shows past the arrow's end by up to 0.2·|cos| of the axis to the eye."""
    cam, view = p.hook("camera()"), p.page.locator("#view").bounding_box()
    tip, eye = np.array(p.hook("tipMatrix()"))[:3, 3], np.array(cam["position"])
    sight = (tip - eye) / np.linalg.norm(tip - eye)
    unit = np.linalg.norm(tip - eye) * min(1.9 * np.tan(np.pi * cam["fov"] / 360) / cam["zoom"], 7) * cam["gizmoSize"] / 4
    start = p.hook("toClient(a)", tip.tolist())
    arrows = []
    for axis in (*np.eye(3), *-np.eye(3)):
        end = p.hook("toClient(a)", (tip + 0.6 * unit * axis).tolist())
        length = float(np.hypot(end["x"] - start["x"], end["y"] - start["y"]))
        cos = abs(float(axis @ sight))
        x, y = (end[k] + room * (end[k] - start[k]) / length for k in "xy")
        if view["x"] + 10 < x < view["x"] + view["width"] - 10 and view["y"] + 10 < y < view["y"] + view["height"] - 10:
            arrows.append((cos, end, 0.2 * cos / (0.6 * np.sqrt(1 - cos**2)) * length))
    _, end, past = min(arrows, key=lambda a: a[0])
    return start, end, past


def test_a_drag_starting_a_few_pixels_off_a_handle_moves_the_target_not_the_camera(opened: Any) -> None:
    """A press that misses a gizmo handle by a few pixels picks it (the handle lights up under the pointer first), so
    the drag moves the target; a press well clear of the gizmo still orbits the camera."""
    p = opened("ur5&meshes=0")
    start, end, past = gizmo_arrow(p, room=60)
    length = np.hypot(end["x"] - start["x"], end["y"] - start["y"])
    along = {k: (end[k] - start[k]) / length for k in "xy"}  # the arrow's direction on the screen
    off = past + 4  # px past the arrow's end: outside the handle as three.js picks it
    near = {k: end[k] + off * along[k] for k in "xy"}
    assert off < 14, off  # a few pixels
    camera, target = p.hook("camera()")["position"], p.hook("target()")["translation"]
    p.page.mouse.move(near["x"], near["y"])
    assert p.hook("gizmoAxis()") in ("X", "Y", "Z")  # the handle lights up: pressing here picks it
    drag(p, near, -25 * along["x"], -25 * along["y"])  # back along the arrow: a few centimetres towards the base
    p.page.wait_for_function("() => !window.kinserveDebug.dragging()")
    moved = np.linalg.norm(np.array(p.hook("target()")["translation"]) - np.array(target))
    assert moved > 0.01, moved
    np.testing.assert_allclose(p.hook("camera()")["position"], camera, atol=1e-9)  # the camera stayed
    p.shoot("gizmo-near-miss")
    # a press well clear of the handles orbits the camera, and the target stays
    target = p.hook("target()")["translation"]
    far = {k: end[k] + (off + 40) * along[k] for k in "xy"}
    p.page.mouse.move(far["x"], far["y"])
    assert p.hook("gizmoAxis()") is None
    press_and_move(p, far, 40, 0)
    assert np.linalg.norm(np.array(p.hook("camera()")["position"]) - np.array(camera)) > 0.05
    np.testing.assert_allclose(p.hook("target()")["translation"], target, atol=1e-9)
