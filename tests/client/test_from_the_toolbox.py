"""docs/from-the-toolbox.md's scripts: each kinserve block gives what its page says, and what the Robotics Toolbox
block before it gives, result by result.

tests/test_docs.py runs the kinserve blocks; here each one runs beside the toolbox block before it (marked not
run there: the toolbox is not a dependency). Point ``KINSERVE_RTB_PATH`` at a folder holding roboticstoolbox-python
(``pip install --target DIR roboticstoolbox-python``; .ci/run makes one) for the comparison; without it only the
kinserve side's figures are checked."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from ..live import LiveServer, live_server
from ..test_docs import DOCS_URL, ROOT, page_blocks

PAGE = "docs/from-the-toolbox.md"


def pairs() -> list[tuple[str, str]]:
    """(toolbox block, kinserve block): each block marked not run, and the one after it."""
    blocks = [b for b in page_blocks(PAGE) if b.lang == "python"]
    found = [(b.code, blocks[k + 1].code) for k, b in enumerate(blocks) if b.not_run is not None]
    assert len(found) == 2 and all("roboticstoolbox" in rtb and "kinserve" in ks for rtb, ks in found)
    return found


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with live_server(tmp_path_factory.mktemp("toolbox-page"), env={"KINSERVE_IK_PROCESSES": "0"}) as s:
        yield s


def run(code: str, url: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The block's variables after running it from the repository's root (its paths are relative to it)."""
    monkeypatch.chdir(ROOT)
    namespace: dict[str, Any] = {"__name__": "__page__"}
    exec(compile(code.replace(DOCS_URL, url), PAGE, "exec"), namespace)  # the page's own example
    return namespace


def toolbox() -> None:
    path = os.environ.get("KINSERVE_RTB_PATH")
    if path and path not in sys.path:
        sys.path.append(path)  # after the virtualenv: the toolbox runs on the service's numpy
    pytest.importorskip("roboticstoolbox")


def close(a: Any, b: Any, atol: float = 1e-9) -> None:
    np.testing.assert_allclose(np.asarray(getattr(a, "A", a), dtype=float), np.asarray(getattr(b, "A", b), dtype=float), rtol=0, atol=atol)


def test_the_kinserve_puma_script_gives_the_figures_the_page_states(server: LiveServer, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("spatialmath")
    ks = run(pairs()[0][1], server.url, monkeypatch)
    assert round(ks["w"], 4) == 0.0593
    np.testing.assert_allclose(ks["g"], [0, 33.964, 8.757, -0.0047, 0.0227, 0], atol=6e-4)
    assert ks["sol"].success and ks["sol"].reason == "" and ks["reach"].success
    assert ks["sol"].residual <= 2e-12  # E ≤ 2·tol: each error ≤ √(2·tol)
    close(np.linalg.norm(ks["quaternion"]), 1.0)


def test_the_puma_script_gives_the_toolboxs_results(server: LiveServer, monkeypatch: pytest.MonkeyPatch) -> None:
    toolbox()
    rtb_code, ks_code = pairs()[0]
    rtb, ks = run(rtb_code, server.url, monkeypatch), run(ks_code, server.url, monkeypatch)
    for name in ("T", "target", "J0", "Je", "w", "w_trans", "g"):
        close(ks[name], rtb[name])
    close(ks["tau"], rtb["tau"], atol=1e-9 * np.abs(rtb["tau"]).max())
    assert ks["sol"].success and rtb["sol"].success and ks["reach"].success and rtb["reach"].success
    # kinserve's solutions on the toolbox's robot reach the target within √(2·tol) per error (E ≤ tol each side)
    close(rtb["puma"].fkine(ks["sol"].q), rtb["target"], atol=2 * np.sqrt(2e-12))
    close(rtb["puma"].fkine(ks["reach"].q).t, rtb["target"].t, atol=2 * np.sqrt(2e-10))
    xyzw = np.asarray(ks["quaternion"])
    wxyz = np.asarray(rtb["quaternion"])
    close(np.roll(xyzw, 1) * np.sign(xyzw[3] * wxyz[0]), wxyz, atol=1e-6)  # the same rotation, scalar last / first


def test_the_urdf_script_gives_the_toolboxs_results(server: LiveServer, monkeypatch: pytest.MonkeyPatch) -> None:
    toolbox()
    rtb_code, ks_code = pairs()[1]
    rtb, ks = run(rtb_code, server.url, monkeypatch), run(ks_code, server.url, monkeypatch)
    close(ks["T"], rtb["T"])
    close(ks["J0"], rtb["J0"])
