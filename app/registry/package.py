"""A robot package: a URDF, the mesh files it names and optionally an SRDF, read from an uploaded archive.

The URDF's ``<mesh filename>`` URIs (of ``<visual>`` and ``<collision>`` elements) are resolved inside the
archive, never on the service's file system:

* ``package://<pkg>/<path>``: ``<path>`` in the archive's folder that holds a ``package.xml`` whose ``<name>``
  is ``pkg``, else the folder named ``pkg`` (the shallowest one; two at the same depth answer 422); the archive's
  root when its own ``package.xml`` names ``pkg``;
* ``file://<path>`` and a bare relative ``<path>``: relative to the URDF's folder (an absolute ``file:///…``
  names a file outside the archive and answers 422);
* any other scheme (``http://``…) answers 422.

A URI that climbs above the archive's root (``..``), names a file the archive lacks, or has an extension other
than ``.stl``, ``.dae``, ``.obj``, ``.ply`` (any case) answers 422 naming it. The meshes are kept by their URI
as the URDF writes it (the key of ``GET /robots/{id}/meshes/{path}``: the URI without ``package://`` or
``file://``), each with the SHA-256 of its bytes, which the robot's content id includes.
"""

from __future__ import annotations

import hashlib
import posixpath
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from lxml import etree

from ..errors import InvalidRobot
from .archive import Archive, ArchiveLimits, member_name, open_archive
from .visual import MEDIA_TYPES
from .xmlread import decode_urdf, read_xml

MAX_URI_CHARS = 1024  # longest mesh URI a package's URDF may write
MAX_PACKAGE_XML_BYTES = 1 << 20
SCHEMES = ("package://", "file://")


@dataclass(frozen=True)
class Package:
    """What a robot package holds: the URDF (and SRDF) text, each mesh URI's file bytes and digest, and which
    URIs its ``<visual>`` elements name."""

    urdf: str
    srdf: str | None
    files: Mapping[str, bytes]  # mesh URI as the URDF writes it → the file's bytes
    digests: Mapping[str, str] = field(default_factory=dict)  # mesh URI → SHA-256 (hex) of its bytes
    visual: tuple[str, ...] = ()


@dataclass(frozen=True)
class PackageFiles:
    """What a robot loaded as a package serves: its URDF, and its meshes by the path they are served under
    (:func:`mesh_key`) with their URI and digest; ``has_visual``: whether its ``<visual>`` elements name any."""

    urdf: str
    meshes: Mapping[str, tuple[str, str]]  # served path → (URI as the URDF writes it, SHA-256 of the file)
    has_visual: bool

    @classmethod
    def of(cls, urdf: str, digests: Mapping[str, str]) -> PackageFiles:
        visual, _ = mesh_uris(read_xml(urdf))
        meshes = {mesh_key(uri): (uri, digest) for uri, digest in digests.items()}
        return cls(urdf, meshes, any(uri in digests for uri in visual))


def mesh_key(uri: str) -> str:
    """The path a mesh is served under (``GET /robots/{id}/meshes/{path}``): its URI without ``package://`` or ``file://``."""
    for scheme in SCHEMES:
        if uri.startswith(scheme):
            return uri[len(scheme) :]
    return uri


def mesh_uris(root: etree._Element) -> tuple[list[str], list[str]]:
    """The distinct mesh URIs of a URDF's ``<visual>`` and of its ``<collision>`` elements, in document order."""
    def named(kind: str) -> list[str]:
        return list(dict.fromkeys(str(m.get("filename") or "") for m in root.iterfind(f"link/{kind}/geometry/mesh")))

    return named("visual"), named("collision")


def _package_name(archive: Archive, name: str) -> str | None:
    """The ``<name>`` a ``package.xml`` gives (None when it cannot be read: it then names no package)."""
    if archive.sizes[name] > MAX_PACKAGE_XML_BYTES:
        return None
    text = decode_urdf(archive.read(name), "package.xml")
    if "<!" in text.replace("<!--", ""):
        return None  # a DOCTYPE, ENTITY or CDATA: not a package.xml a service reads
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)
    try:
        root = etree.fromstring(text.encode("utf-8"), parser=parser)
    except (etree.XMLSyntaxError, UnicodeEncodeError):
        return None
    found = root.findtext("name") if root.tag == "package" else None
    return found.strip() if found else None


def package_folders(archive: Archive) -> dict[str, str]:
    """Package name → its folder in the archive ("" for the root): folders with a ``package.xml`` naming it,
    then folders named like it (the shallowest; 422 when two at one depth are)."""
    by_xml: dict[str, str] = {}
    for name in sorted(archive.sizes, key=lambda n: (n.count("/"), n)):
        if PurePosixPath(name).name == "package.xml":
            pkg = _package_name(archive, name)
            if pkg and pkg not in by_xml:
                by_xml[pkg] = posixpath.dirname(name)
    by_folder: dict[str, list[str]] = {}
    for folder in archive.dirs:
        if folder:
            by_folder.setdefault(PurePosixPath(folder).name, []).append(folder)
    out = dict(by_xml)
    for pkg, folders in by_folder.items():
        if pkg in out:
            continue
        depth = min(f.count("/") for f in folders)
        shallowest = sorted(f for f in folders if f.count("/") == depth)
        if len(shallowest) > 1:
            out[pkg] = "\0" + "\0".join(shallowest)  # ambiguous: only an error if a URI names it
        else:
            out[pkg] = shallowest[0]
    return out


def _inside(folder: str, path: str, uri: str) -> str:
    """``path`` (relative, POSIX) from ``folder`` within the archive; 422 when it climbs above the archive's root."""
    parts: list[str] = [p for p in folder.split("/") if p]
    for part in path.split("/"):
        if part in ("", "."):
            continue
        if part == "..":
            if not parts:
                raise InvalidRobot(f"mesh {uri[:200]!r} points outside the archive (its '..' climb above the archive's root)")
            parts.pop()
        else:
            parts.append(part)
    return "/".join(parts)


def resolve(uri: str, urdf_path: str, archive: Archive, packages: Mapping[str, str]) -> str:
    """The archive member a mesh URI names (see the module docstring); 422 naming the URI otherwise."""
    shown = uri[:200]
    if not uri:
        raise InvalidRobot("a <mesh> of the urdf has no filename")
    if len(uri) > MAX_URI_CHARS:
        raise InvalidRobot(f"mesh {shown!r}…: the URI is {len(uri)} characters, over {MAX_URI_CHARS}")
    if "\\" in uri or "\0" in uri:
        raise InvalidRobot(f"mesh {shown!r}: a backslash or NUL in a mesh URI is refused (URIs use /)")
    suffix = PurePosixPath(uri).suffix.lower()
    if suffix not in MEDIA_TYPES:
        raise InvalidRobot(f"mesh {shown!r}: only {', '.join(MEDIA_TYPES)} meshes are read (any case); got {suffix or 'no extension'!r}")
    if uri.startswith("package://"):
        pkg, _, rest = uri.removeprefix("package://").partition("/")
        folder = packages.get(pkg)
        if folder is None:
            known = ", ".join(repr(p) for p in sorted(packages)[:20]) or "none"
            raise InvalidRobot(
                f"mesh {shown!r}: the archive holds no package {pkg[:100]!r} (a folder of that name, or with a package.xml "
                f"naming it); its folders and packages: {known}"
            )
        if folder.startswith("\0"):
            raise InvalidRobot(f"mesh {shown!r}: several folders of the archive are named {pkg[:100]!r} ({', '.join(folder.split(chr(0))[1:])[:300]}); add a package.xml naming it to one")
        member = _inside(folder, rest, uri)
    else:
        path = uri.removeprefix("file://")
        if "://" in uri and not uri.startswith("file://"):
            raise InvalidRobot(f"mesh {shown!r}: only package://, file:// and relative paths are read from a package")
        if path.startswith("/") or (len(path) > 1 and path[1] == ":"):
            raise InvalidRobot(
                f"mesh {shown!r} names an absolute path, outside the archive; write it relative to the urdf's folder, or as package://<pkg>/…"
            )
        member = _inside(posixpath.dirname(urdf_path), path, uri)
    if member not in archive.sizes:
        raise InvalidRobot(f"mesh {shown!r} is not in the archive (it resolves to {member[:200]!r}, which the archive does not hold)")
    return member


def _pick(archive: Archive, field_name: str, given: str | None, suffix: str) -> str | None:
    """The member ``given`` names (422 when absent), else the archive's only ``suffix`` file (None when it has none)."""
    if given is not None:
        try:
            name = member_name(given)
        except InvalidRobot:
            name = given
        if name not in archive.sizes:
            close = [n for n in archive.sizes if n.lower().endswith(suffix)][:10]
            raise InvalidRobot(f"{field_name} names {given[:200]!r}, which the archive does not hold; its {suffix} files: {', '.join(close) or 'none'}")
        return name
    found = sorted(n for n in archive.sizes if n.lower().endswith(suffix))
    if len(found) > 1:
        raise InvalidRobot(f"the archive holds {len(found)} {suffix} files ({', '.join(found[:10])}); name one with the field {field_name}")
    return found[0] if found else None


def read_package(data: bytes, urdf: str | None = None, srdf: str | None = None, limits: ArchiveLimits = ArchiveLimits()) -> Package:
    """The package in an archive's bytes: its URDF (``urdf``: its path in the archive, needed when it holds
    several), its SRDF (``srdf``, or the only ``.srdf`` it holds) and every mesh its URDF names; 413/422 naming
    what is wrong (:mod:`app.registry.archive`)."""
    archive = open_archive(data, limits)
    urdf_path = _pick(archive, "urdf", urdf, ".urdf")
    if urdf_path is None:
        raise InvalidRobot("the archive holds no .urdf file; put the robot's URDF in it (xacro must be expanded first)")
    srdf_path = _pick(archive, "srdf", srdf, ".srdf")
    text = decode_urdf(archive.read(urdf_path))
    root = read_xml(text)  # the URDF reader's checks (no DOCTYPE, no xacro) before any mesh is looked for
    visual, collision = mesh_uris(root)
    packages = package_folders(archive) if any(u.startswith("package://") for u in visual + collision) else {}
    files: dict[str, bytes] = {}
    served: dict[str, str] = {}  # mesh_key → the member it serves
    for uri in dict.fromkeys(visual + collision):
        member = resolve(uri, urdf_path, archive, packages)
        other = served.setdefault(mesh_key(uri), member)
        if other != member:
            raise InvalidRobot(f"mesh {uri[:200]!r} and another URI of the urdf are both served as {mesh_key(uri)[:200]!r} but name different files; write them alike")
        files[uri] = archive.read(member)
    return Package(
        urdf=text,
        srdf=None if srdf_path is None else decode_urdf(archive.read(srdf_path), "srdf"),
        files=files,
        digests={uri: hashlib.sha256(blob).hexdigest() for uri, blob in files.items()},
        visual=tuple(visual),
    )
