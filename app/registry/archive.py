"""An uploaded archive (``.zip`` or ``.tar.gz``), read safely into memory: its member names checked, its sizes
bounded before anything big is decompressed, nothing extracted to disk.

What is refused, before a member's bytes are read (422 unless said otherwise):

* a format other than zip or gzip-compressed tar (recognised by its first bytes, not its name);
* more than ``max_files`` members, directories included (413, ``KINSERVE_MAX_PACKAGE_FILES``);
* members whose sizes add up to more than ``max_unpacked_bytes`` (413, ``KINSERVE_MAX_PACKAGE_UNPACKED_BYTES``):
  a zip's declared sizes are added up first, and every member is read no further than its declared size (a
  member that holds more is refused); a tar.gz is decompressed only up to the bound (plus the tar headers of
  ``max_files`` members), so a gzip bomb stops there;
* a name that is absolute (``/…``), holds a drive letter (``C:``), a backslash, a ``..`` part, a control
  character, or bytes that are not UTF-8; two members with the same name (after ``./`` and ``//`` are
  dropped);
* symbolic and hard links, device files and FIFOs (only regular files and directories are read: a link is
  never followed); an encrypted zip member;
* an archive inside the archive (a member named ``.zip``, ``.tar``, ``.gz``, ``.tgz``, … or starting with a
  zip or gzip signature).

Members are read lazily (:meth:`Archive.read`), so files the robot does not need are never decompressed
from a zip.
"""

from __future__ import annotations

import io
import re
import stat
import tarfile
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import InvalidRobot, TooLarge

FORMATS = "a .zip or a .tar.gz (gzip-compressed tar) archive"
TAR_HEADER_BYTES = 1024  # a member's tar header and padding, at most (PAX headers besides: TAR_SLACK_BYTES)
TAR_SLACK_BYTES = 1 << 20
MAX_NAME_CHARS = 1024  # longest member name, characters
NESTED = (".zip", ".tar", ".gz", ".tgz", ".bz2", ".xz", ".zst", ".7z", ".rar", ".jar", ".whl")
_SIGNATURES = (b"PK\x03\x04", b"PK\x05\x06", b"\x1f\x8b", b"7z\xbc\xaf", b"Rar!")
_DRIVE = re.compile(r"^[A-Za-z]:")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


@dataclass(frozen=True)
class ArchiveLimits:
    """Bounds on an archive: its members (directories included) and their bytes once unpacked."""

    max_files: int = 1000
    max_unpacked_bytes: int = 64 << 20


def member_name(raw: str) -> str:
    """A member's name as a relative POSIX path without ``.`` or empty parts; 422 naming what is wrong with it."""
    shown = raw[:200]
    try:
        raw.encode("utf-8")
    except UnicodeEncodeError:
        raise InvalidRobot(f"archive member {shown!r}: its name is not UTF-8; name the files in UTF-8") from None
    if len(raw) > MAX_NAME_CHARS:
        raise InvalidRobot(f"archive member {shown!r}…: its name is {len(raw)} characters, over {MAX_NAME_CHARS}")
    if "\\" in raw:
        raise InvalidRobot(f"archive member {shown!r}: a backslash in a name is refused (the archive's paths use /)")
    if _CONTROL.search(raw):
        raise InvalidRobot(f"archive member {shown!r}: a control character in a name is refused")
    if raw.startswith("/") or _DRIVE.match(raw):
        raise InvalidRobot(f"archive member {shown!r}: an absolute path is refused (every name must be relative to the archive)")
    parts = [p for p in raw.split("/") if p not in ("", ".")]
    if ".." in parts:
        raise InvalidRobot(f"archive member {shown!r}: a '..' part is refused (it would point outside the archive)")
    return "/".join(parts)


class Archive:
    """The members of an archive: name → size (bytes once unpacked), each read on demand within the budget."""

    def __init__(self, sizes: dict[str, int], read: Callable[[str], bytes], dirs: frozenset[str]) -> None:
        self.sizes = sizes
        self.dirs = dirs  # every folder a member lies in, or that the archive lists ("" is the root)
        self._read = read

    def read(self, name: str) -> bytes:
        """A member's bytes (at most its size, which the archive's bound already counts)."""
        return self._read(name)


def _folders(names: list[str]) -> frozenset[str]:
    out = {""}
    for name in names:
        parts = name.split("/")
        out.update("/".join(parts[:k]) for k in range(1, len(parts)))
    return frozenset(out)


def _check_member(name: str, head: bytes) -> None:
    if name.lower().endswith(NESTED) or head.startswith(_SIGNATURES):
        raise InvalidRobot(
            f"archive member {name[:200]!r} is itself an archive; archives inside the archive are refused: put its files in the archive itself"
        )


def _unique(names: list[tuple[str, str]]) -> None:
    seen: dict[str, str] = {}
    for raw, name in names:
        if name in seen:
            raise InvalidRobot(f"archive members {seen[name][:200]!r} and {raw[:200]!r} have the same name {name[:200]!r}; each file must be in the archive once")
        seen[name] = raw


def _too_many(count: int, limits: ArchiveLimits) -> TooLarge:
    return TooLarge(f"the archive has {count} or more members; the limit (KINSERVE_MAX_PACKAGE_FILES) is {limits.max_files}")


def _too_big(size: int, limits: ArchiveLimits, how: str = "") -> TooLarge:
    return TooLarge(
        f"the archive's files{how} unpack to more than {limits.max_unpacked_bytes} bytes (at least {size}); the limit "
        f"(KINSERVE_MAX_PACKAGE_UNPACKED_BYTES) is {limits.max_unpacked_bytes}"
    )


def _zip(data: bytes, limits: ArchiveLimits) -> Archive:
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError, NotImplementedError) as exc:
        raise InvalidRobot(f"the archive is not a readable zip file: {str(exc)[:200]}") from None
    if len(infos) > limits.max_files:
        raise _too_many(len(infos), limits)
    entries: dict[str, zipfile.ZipInfo] = {}
    named: list[tuple[str, str]] = []
    listed_dirs: list[str] = []
    total = 0
    for info in infos:
        raw = info.filename
        if not info.flag_bits & 0x800:  # no UTF-8 flag: zipfile decoded the name as cp437; UTF-8 bytes are accepted
            try:
                raw = info.orig_filename.encode("cp437").decode("utf-8")
            except UnicodeError:
                raise InvalidRobot(f"archive member {info.orig_filename[:200]!r}: its name is not UTF-8; name the files in UTF-8") from None
        name = member_name(raw)
        mode = info.external_attr >> 16
        if info.create_system == 3 and stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            kind = "a symbolic link" if stat.S_ISLNK(mode) else "not a regular file"
            raise InvalidRobot(f"archive member {raw[:200]!r} is {kind}; only regular files and folders are read")
        if info.is_dir():
            listed_dirs.append(name)
            continue
        if info.flag_bits & 0x1:
            raise InvalidRobot(f"archive member {raw[:200]!r} is encrypted; send it unencrypted")
        named.append((raw, name))
        entries[name] = info
        total += info.file_size
        if total > limits.max_unpacked_bytes:
            raise _too_big(total, limits, " (as the zip declares them)")
    _unique(named)

    def read(name: str) -> bytes:
        info = entries[name]
        try:
            with zf.open(info) as fh:
                out = fh.read(info.file_size + 1)  # never more than one byte past what it declares
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, NotImplementedError, zlib.error) as exc:
            raise InvalidRobot(f"archive member {name[:200]!r} cannot be read: {str(exc)[:200]}") from None
        if len(out) != info.file_size:
            raise InvalidRobot(f"archive member {name[:200]!r} holds more or fewer bytes than the zip declares ({info.file_size})")
        _check_member(name, out[:8])
        return out

    for name in entries:
        _check_member(name, b"")
    return Archive({n: i.file_size for n, i in entries.items()}, read, _folders(list(entries)) | frozenset(listed_dirs))


def gunzip(data: bytes, bound: int) -> bytes:
    """``data`` decompressed (every gzip member of it), stopping once it would pass ``bound`` bytes (413)."""
    out = bytearray()
    rest = data
    while rest:
        inflate = zlib.decompressobj(wbits=31)
        while True:
            try:
                out += inflate.decompress(rest, bound + 1 - len(out))
            except zlib.error as exc:
                raise InvalidRobot(f"the archive is not a readable gzip file: {exc}") from None
            if len(out) > bound:
                raise TooLarge(f"the archive decompresses to more than {bound} bytes")
            rest = inflate.unconsumed_tail
            if inflate.eof:
                rest = inflate.unused_data
                break
            if not rest:
                raise InvalidRobot("the archive is not a readable gzip file: it ends before its compressed data does")
        if not rest.strip(b"\0"):  # zero padding after the last member (some tools add it)
            break
    return bytes(out)


def _tar(data: bytes, limits: ArchiveLimits) -> Archive:
    bound = limits.max_unpacked_bytes + TAR_HEADER_BYTES * (limits.max_files + 2) + TAR_SLACK_BYTES
    try:
        raw_tar = gunzip(data, bound)
    except TooLarge:
        raise _too_big(bound, limits, " and their tar headers") from None
    members: dict[str, tarfile.TarInfo] = {}
    named: list[tuple[str, str]] = []
    listed_dirs: list[str] = []
    total = count = 0
    try:
        tf = tarfile.open(fileobj=io.BytesIO(raw_tar), mode="r:", encoding="utf-8", errors="surrogateescape")
        for info in tf:
            count += 1
            if count > limits.max_files:
                raise _too_many(count, limits)
            name = member_name(info.name)
            if info.issym() or info.islnk():
                kind = "a symbolic link" if info.issym() else "a hard link"
                raise InvalidRobot(f"archive member {info.name[:200]!r} is {kind} (to {info.linkname[:200]!r}); links are refused, never followed")
            if info.isdir():
                listed_dirs.append(name)
                continue
            if not info.isreg():
                raise InvalidRobot(f"archive member {info.name[:200]!r} is a device, FIFO or other special file; only regular files and folders are read")
            named.append((info.name, name))
            members[name] = info
            total += info.size
            if total > limits.max_unpacked_bytes:
                raise _too_big(total, limits)
    except tarfile.TarError as exc:
        raise InvalidRobot(f"the archive is gzip-compressed but not a readable tar file: {str(exc)[:200]}") from None
    _unique(named)
    for name in members:
        _check_member(name, b"")

    def read(name: str) -> bytes:
        info = members[name]
        out = raw_tar[info.offset_data : info.offset_data + info.size]
        if len(out) != info.size:
            raise InvalidRobot(f"archive member {name[:200]!r} ends before the {info.size} bytes its header declares")
        _check_member(name, out[:8])
        return out

    return Archive({n: i.size for n, i in members.items()}, read, _folders(list(members)) | frozenset(listed_dirs))


def open_archive(data: bytes, limits: ArchiveLimits = ArchiveLimits()) -> Archive:
    """The members of a zip or gzip-compressed tar archive (by its first bytes); 422 for any other format."""
    if data.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return _zip(data, limits)
    if data.startswith(b"\x1f\x8b"):
        return _tar(data, limits)
    raise InvalidRobot(f"file is not an archive the service reads: send {FORMATS} (it is recognised by its first bytes, not its name)")
