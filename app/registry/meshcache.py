"""This process's local copies of package files (meshes, URDFs), for coal to load and the mesh route to serve.

A package's meshes live in the robot store (:meth:`app.registry.records.Store.put_blob`), which replicas share;
each replica keeps the ones it uses in ``KINSERVE_MESH_CACHE_DIR`` as ``<sha256><ext>`` (the extension tells
coal's loader the format), written atomically and shared by every robot whose files have those bytes. The
folder is bounded by ``KINSERVE_MESH_CACHE_BYTES``: past it, the files used least recently are removed, never
one used in the last :data:`GRACE_S` seconds (a build or an answer may be reading it), and fetched again from
the store when next needed.

The folder also keeps a gzip copy of each file the mesh route served compressed (``<key>.gz``,
:meth:`MeshCache.gzipped`), under the same bound.
"""

from __future__ import annotations

import gzip
import logging
import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import StorageError
from .records import DIGEST

log = logging.getLogger("kinserve.store")
GRACE_S = 300.0  # a cached file used this recently is never removed
DEFAULT_MESH_CACHE_BYTES = 1 << 30
GZIP_LEVEL = 6  # made once per file and kept: COLLADA ~3.6× smaller, STL ~2.8× (level 9: 1% smaller, 2.5× the CPU)
UNWRITABLE_RETRY_S = 60.0  # after a failed write, how long gzipped() serves files as they are without trying


class MeshCache:
    """Files by content, ``<folder>/<sha256><suffix>``, at most about ``max_bytes`` of them; safe across threads
    and processes sharing the folder."""

    def __init__(self, folder: Path, max_bytes: int = DEFAULT_MESH_CACHE_BYTES, grace_s: float = GRACE_S) -> None:
        self.folder = Path(folder)
        self.max_bytes = max_bytes
        self.grace_s = grace_s
        self._lock = threading.Lock()
        self._unwritable_until = 0.0

    def _path(self, digest: str, suffix: str) -> Path:
        if not DIGEST.fullmatch(digest) or not suffix.startswith(".") or not suffix[1:].isalnum():
            raise StorageError(f"a file {digest[:80]!r}{suffix[:20]!r} cannot be cached")
        return self.folder / f"{digest}{suffix.lower()}"

    def get(self, digest: str, suffix: str) -> Path | None:
        """The cached file, marked as just used; None when it is not cached."""
        path = self._path(digest, suffix)
        try:
            os.utime(path)
        except OSError:
            return None
        return path

    def put(self, digest: str, suffix: str, data: bytes) -> Path:
        """The cached file of ``data`` (whose SHA-256 is ``digest``), written now unless it is there; 507 if the
        folder cannot be written."""
        path = self.get(digest, suffix)
        if path is not None:
            return path
        path = self._path(digest, suffix)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".tmp-", suffix=".partial")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                os.replace(tmp, path)  # the same bytes under the same name: replacing another writer's copy is harmless
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
        except OSError as exc:
            raise StorageError(
                f"could not cache a mesh file in {self.folder}: {exc.strerror or exc} (KINSERVE_MESH_CACHE_DIR); nothing was changed"
            ) from None
        self._trim()
        return path

    def fetch(self, digest: str, suffix: str, read: Callable[[], bytes | None]) -> Path | None:
        """The cached file, or ``read()``'s bytes cached now (None when ``read`` finds none)."""
        path = self.get(digest, suffix)
        if path is not None:
            return path
        data = read()
        return None if data is None else self.put(digest, suffix, data)

    def gzipped(self, key: str, source: Path) -> Path | None:
        """The gzip copy of ``source``, ``<key>.gz``, compressed now unless cached; None when the folder cannot be
        written (the file is then served as it is). ``key``: the SHA-256 of the file's bytes, or of whatever
        names them for good (path, size and modification time of a file that is never rewritten in place)."""
        if time.monotonic() < self._unwritable_until:
            return None
        try:
            return self.fetch(key, ".gz", lambda: gzip.compress(source.read_bytes(), compresslevel=GZIP_LEVEL, mtime=0))
        except StorageError as exc:
            self._unwritable_until = time.monotonic() + UNWRITABLE_RETRY_S
            log.warning("files are served uncompressed for %.0f s: %s", UNWRITABLE_RETRY_S, exc.message)
            return None

    def _trim(self) -> None:
        """Remove the least recently used files until the folder is within ``max_bytes`` (sparing recent ones)."""
        with self._lock:
            try:
                entries = [(e.stat().st_mtime, e.stat().st_size, e.path) for e in os.scandir(self.folder) if e.is_file() and not e.name.startswith(".")]
            except OSError:
                return
            total = sum(size for _, size, _ in entries)
            if total <= self.max_bytes:
                return
            recent = time.time() - self.grace_s
            for mtime, size, path in sorted(entries):
                if total <= self.max_bytes or mtime > recent:
                    break
                try:
                    os.unlink(path)
                    total -= size
                except OSError:
                    continue
            if total > self.max_bytes:
                log.info("the mesh cache %s holds %d bytes, over %d: its files are all in use (KINSERVE_MESH_CACHE_BYTES)", self.folder, total, self.max_bytes)
