"""Hostile URDF through the HTTP API: encodings that hide a DOCTYPE, declarations that are not ones,
overflowing axes, robots too big for Pinocchio's working memory, and other XML and URDF tricks.

Every refusal is a 4xx with a message naming the element, answers within a second, stores nothing
and echoes no entity text.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from fastapi.testclient import TestClient
from httpx import Response

from app.config import Settings
from app.registry import xmlread

from ..api.test_robots import MIMIC_URDF
from ..conftest import client_with

SECRET = "PWNED-ENTITY-TEXT"
LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'


def arm(axis2: str = "0 1 0", link_a: str = "", extra: str = "", name: str = "arm") -> str:
    """A 2-joint arm: j1 about z, j2 about ``axis2``; ``link_a`` goes inside link a, ``extra`` inside <robot>."""
    return f"""<robot name="{name}"><link name="base"/><link name="a">{link_a}</link><link name="b"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{LIMIT}</joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0.2"/><axis xyz="{axis2}"/>{LIMIT}</joint>
{extra}</robot>"""


def chain(n: int, fixed_from: int | None = None) -> str:
    """A chain of ``n`` joints (revolute, fixed from index ``fixed_from`` on)."""
    parts = ['<robot name="chain"><link name="l0"/>']
    for i in range(1, n + 1):
        kind = "fixed" if fixed_from is not None and i >= fixed_from else "revolute"
        parts.append(
            f'<link name="l{i}"/><joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{LIMIT}</joint>'
        )
    return "".join(parts) + "</robot>"


ENTITY_DOC = f'<!DOCTYPE robot [<!ENTITY x "{SECRET}">]>' + arm(name="&x;").replace(
    '<link name="b"/>', '<link name="b">&x;</link>'
)


def timed(call: Callable[..., Response], *args: object, **kw: object) -> tuple[Response, float]:
    start = time.perf_counter()
    r = call(*args, **kw)
    return r, time.perf_counter() - start


def assert_refused(client: TestClient, r: Response, elapsed: float, status: int, *words: str) -> str:
    """``r`` is a fast ``status`` whose detail names every one of ``words``; nothing stored, no entity text."""
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str) and all(w in detail for w in words), detail
    assert SECRET not in r.text
    assert elapsed < 1.0, f"refusal took {elapsed:.2f} s"
    assert client.get("/robots").json() == []
    return detail


def upload(client: TestClient, data: bytes) -> tuple[Response, float]:
    return timed(client.post, "/robots/upload", files={"file": ("r.urdf", data)})


# -- 1. encodings ---------------------------------------------------------------------------------
ENCODINGS = ["utf-16-le", "utf-16-be", "utf-32-le", "utf-32-be", "utf-8"]
BOMS = {"utf-16-le": b"\xff\xfe", "utf-16-be": b"\xfe\xff", "utf-32-le": b"\xff\xfe\x00\x00", "utf-32-be": b"\x00\x00\xfe\xff"}
BOMS["utf-8"] = b"\xef\xbb\xbf"


@pytest.mark.parametrize("bom", [False, True], ids=["no-bom", "bom"])
@pytest.mark.parametrize("declared", [False, True], ids=["bare", "declared"])
@pytest.mark.parametrize("encoding", ENCODINGS)
def test_entity_in_any_encoding_is_refused(client: TestClient, encoding: str, declared: bool, bom: bool) -> None:
    text = (f'<?xml version="1.0" encoding="{encoding.upper()[:6]}"?>' if declared else "") + ENTITY_DOC
    data = (BOMS[encoding] if bom else b"") + text.encode(encoding)
    assert_refused(client, *upload(client, data), 422, "DOCTYPE", "line 1")


def test_utf7_cannot_smuggle_a_doctype(client: TestClient) -> None:
    data = ('<?xml version="1.0" encoding="UTF-7"?>' + ENTITY_DOC).replace("<!", "+ADwAIQ-").encode("ascii")
    assert b"<!" not in data and data.decode("utf-7").count("<!") == 2
    assert_refused(client, *upload(client, data), 422, "DOCTYPE")


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_utf16_and_utf32_files_load_like_their_text(client: TestClient, encoding: str) -> None:
    """With a BOM: the same robot (and id) as the text sent as JSON; without one, declared: accepted too."""
    by_json = client.post("/robots", json={"urdf": arm()}).json()
    r = client.post("/robots/upload", files={"file": ("r.urdf", BOMS[encoding] + arm().encode(encoding))})
    assert r.status_code == 200 and r.json()["id"] == by_json["id"], r.text  # 200: the same robot again
    declared = f'<?xml version="1.0" encoding="{encoding.upper()}"?>\n' + arm()
    r = client.post("/robots/upload", files={"file": ("r.urdf", declared.encode(encoding))})
    assert r.status_code == 201 and r.json()["joints"] == by_json["joints"], r.text


def test_declared_single_byte_encoding_is_honoured(client: TestClient) -> None:
    data = b'<?xml version="1.0" encoding="ISO-8859-1"?>' + arm(name="bras_é").encode("latin-1")
    r = client.post("/robots/upload", files={"file": ("r.urdf", data)})
    assert r.status_code == 201 and r.json()["name"] == "bras_é", r.text


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b'<?xml version="1.0" encoding="klingon-8"?><robot name="x"/>', ["klingon-8", "not a known text encoding"]),
        (b'<?xml version="1.0" encoding="UTF-16"?><robot name="x"/>', ["UTF-16", "ASCII-compatible"]),
        (arm(name="bras_é").encode("latin-1"), ["not valid utf-8", "XML declaration"]),
        (b"\xff\xfe<\x00r\x00o", ["not valid utf-16-le"]),
        (b"\xef\xbb\xbf<robot name='x'/>", ["defines no <link>"]),
    ],
)
def test_undecodable_files_are_refused(client: TestClient, data: bytes, words: list[str]) -> None:
    assert_refused(client, *upload(client, data), 422, *words)


# -- 2. declarations that are not declarations ----------------------------------------------------
@pytest.mark.parametrize(
    "text",
    [
        f'<!-- <!DOCTYPE r [<!ENTITY x "{SECRET}">]> -->' + arm(),
        arm(link_a=f'<!-- <!DOCTYPE r [<!ENTITY x "{SECRET}">]> -->'),
        arm(link_a=f'<![CDATA[<!DOCTYPE r [<!ENTITY x "{SECRET}">]>]]>'),
        f'<?xml version="1.0"?><?note <!DOCTYPE r [<!ENTITY x "{SECRET}">]> ?>' + arm(),
    ],
    ids=["comment-in-prolog", "comment-in-link", "cdata", "processing-instruction"],
)
def test_doctype_text_in_comments_cdata_and_pis_is_not_a_doctype(client: TestClient, text: str) -> None:
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 201, r.text
    assert SECRET not in r.text
    r = client.post("/robots/upload", files={"file": ("r.urdf", text.encode())})
    assert r.status_code == 200, r.text


@pytest.mark.parametrize(
    "text",
    [ENTITY_DOC, '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>' + arm(name="&x;")],
    ids=["internal", "external"],
)
def test_parser_refuses_a_dtd_even_if_the_text_check_is_fooled(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, text: str
) -> None:
    monkeypatch.setattr(xmlread, "_declaration", lambda text: None)
    r, elapsed = timed(client.post, "/robots", json={"urdf": text})
    assert_refused(client, r, elapsed, 422, "entity")  # ours, or libxml2's "references external entity"
    assert "root:" not in r.text


# -- 3. axes --------------------------------------------------------------------------------------
def jacobian(client: TestClient, text: str, q: list[float]) -> np.ndarray:
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 201, r.text
    out = client.post(f"/robots/{r.json()['id']}/jacobian", json={"q": q})
    assert out.status_code == 200, out.text
    return np.array(out.json()["jacobian"])


@pytest.mark.parametrize(
    ("huge", "unit"),
    [("1e200 0 0", "1 0 0"), ("1e308 1e308 0", "1 1 0"), ("-1e300 0 1e300", "-1 0 1"), ("1e-300 0 0", "1 0 0")],
)
def test_extreme_axes_are_normalised_before_pinocchio(client: TestClient, huge: str, unit: str) -> None:
    q = [0.3, -0.7]
    expected = jacobian(client, arm(unit), q)
    got = jacobian(client, arm(huge), q)
    assert np.abs(got[:, 1]).max() > 0.1
    np.testing.assert_allclose(got, expected, atol=1e-12, rtol=0)


@pytest.mark.parametrize(
    ("axis", "words"),
    [
        ("0 0 0", ["joint 'j2'", "zero axis", "'0 0 0'"]),
        ("4e-320 0 0", ["joint 'j2'", "zero axis"]),
        ("nan 0 0", ["joint 'j2' axis", "finite"]),
        ("1e999 0 0", ["joint 'j2' axis", "finite"]),
        ("1 0", ["joint 'j2' axis", "3 numbers", "'1 0'"]),
        ("x y z", ["joint 'j2' axis", "3 numbers"]),
    ],
)
def test_bad_axes_are_refused(client: TestClient, axis: str, words: list[str]) -> None:
    assert_refused(client, *timed(client.post, "/robots", json={"urdf": arm(axis)}), 422, *words)


# -- 4. robot size --------------------------------------------------------------------------------
def test_999_joint_chain_is_refused_before_pinocchio_builds_anything(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_build(*args: object, **kw: object) -> None:
        raise AssertionError("Pinocchio was asked to build the model")

    monkeypatch.setattr(pin, "buildModelFromXML", no_build)
    text = chain(999)
    assert len(text) < Settings().max_urdf_bytes
    r, elapsed = timed(client.post, "/robots", json={"urdf": text})
    assert_refused(client, r, elapsed, 413, "999 degrees of freedom", "64", "KINSERVE_MAX_DOF")
    assert_refused(client, *upload(client, text.encode()), 413, "KINSERVE_MAX_DOF")


def test_fixed_and_mimic_joints_do_not_count_as_dof(tmp_path: Path) -> None:
    with client_with(tmp_path, max_dof=3) as c:
        assert_refused(c, *timed(c.post, "/robots", json={"urdf": chain(4)}), 413, "4 degrees of freedom", "is 3")
        r = c.post("/robots", json={"urdf": chain(40, fixed_from=4)})  # 3 revolute + 37 fixed
        assert r.status_code == 201 and r.json()["dof"] == 3, r.text
        r = c.post("/robots", json={"urdf": MIMIC_URDF})  # j1, j2, j4 and j3 mimicking j2
        assert r.status_code == 201 and r.json()["dof"] == 3, r.text


def test_every_builtin_fits_the_default_dof_limit(client: TestClient) -> None:
    r = client.get("/robots/catalog")
    assert r.status_code == 200
    assert max(e["dof"] for e in r.json()) <= Settings().max_dof


def test_long_names_are_refused(client: TestClient) -> None:
    long = "n" * 300
    assert_refused(client, *timed(client.post, "/robots", json={"urdf": arm(name=long)}), 413, "<robot> name", "300")
    text = arm().replace('"j2"', f'"{"j" * 1_500_000}"')
    assert_refused(client, *timed(client.post, "/robots", json={"urdf": text}), 413, "<joint> name", "KINSERVE_MAX_NAME_CHARS")


# -- 5. other XML and URDF tricks -----------------------------------------------------------------
def test_deep_nesting_is_refused_by_the_parser(client: TestClient) -> None:
    depth = 100_000
    text = arm(link_a="<x>" * depth + "</x>" * depth)
    assert len(text) < Settings().max_urdf_bytes
    assert_refused(client, *timed(client.post, "/robots", json={"urdf": text}), 422, "Excessive depth")


@pytest.mark.parametrize("ns", ["http://www.w3.org/2001/XInclude", "http://www.w3.org/2003/XInclude"])
def test_xinclude_is_refused(client: TestClient, ns: str) -> None:
    text = arm(extra=f'<xi:include xmlns:xi="{ns}" href="file:///etc/passwd" parse="text"/>')
    r, elapsed = timed(client.post, "/robots", json={"urdf": text})
    assert_refused(client, r, elapsed, 422, "<xi:include>", "XInclude")
    assert "root:" not in r.text


def test_processing_instructions_are_ignored(client: TestClient) -> None:
    text = '<?xml-stylesheet href="file:///etc/passwd"?>' + arm(link_a="<?php system('id'); ?>")
    r = client.post("/robots", json={"urdf": text})
    assert r.status_code == 201 and "root:" not in r.text, r.text


def test_mass_of_irrelevant_elements_costs_only_the_parse(client: TestClient) -> None:
    visuals = '<visual><geometry><mesh filename="package://x/y.stl"/></geometry></visual>' * 20_000
    for text in (arm(link_a=visuals), arm(link_a="<x/>" * 400_000), arm(extra="<gazebo><a/></gazebo>" * 80_000)):
        assert len(text) < Settings().max_urdf_bytes
        r, elapsed = timed(client.post, "/robots", json={"urdf": text})
        assert r.status_code == 201, r.text
        assert elapsed < 1.5, f"took {elapsed:.2f} s"


@pytest.mark.parametrize(
    ("origin", "words"),
    [("1 " * 500_000, ["joint 'j1' origin xyz", "3 numbers"]), ("1" * 400 + " 0 0", ["joint 'j1' origin xyz", "finite"])],
)
def test_huge_attribute_values_are_refused(client: TestClient, origin: str, words: list[str]) -> None:
    text = arm().replace('<origin xyz="0 0 0.1"/>', f'<origin xyz="{origin}"/>')
    r, elapsed = timed(client.post, "/robots", json={"urdf": text})
    detail = assert_refused(client, r, elapsed, 422, *words)
    assert len(detail) < 500



def test_a_long_malformed_number_is_refused_in_linear_time(client: TestClient) -> None:
    """The service checks numbers against urdfdom's decimal form. Written ``[0-9]+\\.?[0-9]*``, that pattern would
    backtrack on digits followed by anything that is not a number (the two runs of digits split the input in every
    way before failing): O(n²) under the GIL, 4.1 s for 16 000 digits, and one such attribute in a 2 MB URDF
    (KINSERVE_MAX_URDF_BYTES) would hold the whole server, /health too, for hours. ``[0-9]+(?:\\.[0-9]*)?`` is the
    same language, linear: 12 000 digits and an 'x' answer the 422 at once."""
    text = arm().replace('lower="-1"', f'lower="{"1" * 12_000}x"', 1)
    r, elapsed = timed(client.post, "/robots", json={"urdf": text})
    assert_refused(client, r, elapsed, 422, "lower must be a number")
    assert elapsed < 0.3, f"{elapsed:.2f} s to refuse one malformed number"


def mimic(**targets: str) -> str:
    """MIMIC_URDF with <mimic joint=target> added to each named joint (j3 mimics j2 already)."""
    text = MIMIC_URDF
    for joint, target in targets.items():
        text = text.replace(
            f'<joint name="{joint}" type="revolute">', f'<joint name="{joint}" type="revolute"><mimic joint="{target}"/>'
        )
    return text


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (MIMIC_URDF.replace('<mimic joint="j2"', '<mimic joint="j3"'), ["joint 'j3' mimics itself"]),
        (mimic(j2="j3"), ["joint 'j2' mimics 'j3'", "itself a mimic joint", "cycles"]),
        (mimic(j1="j2", j2="j1"), ["joint 'j1' mimics 'j2'", "itself a mimic joint", "cycles"]),
        (mimic(j1="j3"), ["joint 'j1' mimics 'j3'", "itself a mimic joint (of 'j2')", "chains"]),
        (mimic(j1="j2"), ["joint 'j1' mimics 'j2', which is below it"]),
        (MIMIC_URDF.replace('name="j2" type="revolute"', 'name="j2" type="fixed"'), ["mimics 'j2', which is fixed"]),
        (MIMIC_URDF.replace('<mimic joint="j2"', '<mimic joint="nope"'), ["joint 'j3' mimics unknown joint 'nope'"]),
    ],
    ids=["self", "two-cycle", "cycle", "chain", "leader-below", "fixed-target", "unknown"],
)
def test_bad_mimic_joints_are_refused_naming_the_joint(client: TestClient, text: str, words: list[str]) -> None:
    assert_refused(client, *timed(client.post, "/robots", json={"urdf": text}), 422, *words)
