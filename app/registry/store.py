"""The filesystem backend of the robot store (:class:`app.registry.records.Store`): one JSON record per robot under
``<data_dir>/robots/``. The object-store backend is :mod:`app.registry.s3store`;
:func:`app.registry.registry.open_store` picks one.

A robot package's mesh files are blobs beside the records: ``<data_dir>/blobs/<robot id>/<sha256>``, each
named by the SHA-256 of its bytes (checked when read back), written like a record (temporary file, fsync,
``os.link``: create-if-absent) before the record that refers to them, and removed after it.

Writes are atomic (a temporary file in the same folder, fsync, then ``os.link``),
so a crash or a full disk never leaves a partial record; temporaries left by a
killed process are swept at startup once older than a grace period. A record
that does not parse or has the wrong shape is skipped with one warning per
version of the file. Several processes may share the folder: every lookup goes
to the disk, the folder is the single source of truth.

The ``KINSERVE_MAX_ROBOTS`` quota is checked and the record linked while an
exclusive ``flock`` on ``<data_dir>/.robots.lock`` is held, so it holds across threads and
worker processes on one host (and on NFS only where the server supports locks).
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import logging
import os
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import BrokenRecord, KinserveError, StorageError, StoreFull, StoreUnavailable
from .records import _ID, DEFAULT_MAX_RECORD_BYTES, DIGEST, LOCK_TIMEOUT_S, check_record, record_payload

log = logging.getLogger("kinserve.store")
TMP_PREFIX, TMP_SUFFIX = ".tmp-", ".partial"
TMP_GRACE_S = 600.0  # a temporary older than this belongs to a dead writer (a live one needs milliseconds)


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _key(st: os.stat_result) -> tuple[int, int, int]:
    """What identifies one version of a file."""
    return (st.st_mtime_ns, st.st_size, st.st_ino)


class RobotStore:
    """The filesystem backend: atomic JSON records keyed by robot id; never raises a bare ``OSError``."""

    backend = "dir"

    def __init__(
        self, data_dir: Path, *, max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES, tmp_grace_s: float = TMP_GRACE_S
    ) -> None:
        self.folder = Path(data_dir) / "robots"
        self.max_record_bytes = max_record_bytes
        self._lock_path = Path(data_dir) / ".robots.lock"  # beside robots/, which holds records only
        self._thread_lock = threading.Lock()
        self._shapes: dict[str, tuple[tuple[int, int, int], str | None]] = {}  # file name → (stat key, problem)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            log.error("the data directory %s cannot be used: %s (KINSERVE_DATA_DIR)", self.folder, _reason(exc))
            return
        self.sweep(tmp_grace_s)
        try:
            self.ids()  # check every record once now: the warnings show at startup and /health counts right
        except KinserveError:
            pass

    # -- errors -----------------------------------------------------------------
    def _unavailable(self, exc: OSError) -> StoreUnavailable:
        return StoreUnavailable(f"the data directory {self.folder} cannot be read: {_reason(exc)} (KINSERVE_DATA_DIR)")

    def _unwritable(self, what: str, exc: OSError) -> KinserveError:
        if exc.errno in (errno.ENOENT, errno.ENOTDIR) and not self.folder.is_dir():
            return StoreUnavailable(
                f"could not {what}: the data directory {self.folder} is unavailable: {_reason(exc)} (KINSERVE_DATA_DIR)"
            )
        return StorageError(f"could not {what} in {self.folder}: {_reason(exc)}; nothing was changed")

    # -- reading ----------------------------------------------------------------
    def _path(self, robot_id: str) -> Path | None:
        return self.folder / f"{robot_id}.json" if _ID.fullmatch(robot_id) else None

    def exists(self, robot_id: str, fresh: bool = False) -> bool:
        """Whether a record file exists (usable or not); False, never an error, if the folder is unreadable.
        Always a stat: fresh either way."""
        path = self._path(robot_id)
        return path is not None and os.path.isfile(path)

    def known(self, robot_id: str) -> bool:
        """:meth:`exists`: a stat, cheap enough for every request, so another process's delete shows at once."""
        return self.exists(robot_id)

    def _parse(self, path: Path, robot_id: str, size: int) -> tuple[dict[str, Any] | None, str | None]:
        """(record, None) or (None, why it is unusable); FileNotFoundError if it is gone."""
        if size > self.max_record_bytes:
            return None, f"it is {size} bytes, over {self.max_record_bytes}"
        try:
            raw = json.loads(path.read_bytes())
        except FileNotFoundError:
            raise
        except (OSError, ValueError, RecursionError) as exc:  # RecursionError: nesting too deep
            return None, f"it does not parse: {type(exc).__name__}: {str(exc)[:200]}"
        problem = check_record(raw, robot_id)
        return (None, problem) if problem else (raw, None)

    def read(self, robot_id: str) -> dict[str, Any] | None:
        """The record, None if absent; :class:`BrokenRecord` (404 with the reason) if unusable."""
        path = self._path(robot_id)
        if path is None:
            return None
        record: dict[str, Any] | None = None
        problem: str | None = None
        try:
            st = path.stat()
            known = self._shapes.get(path.name)
            if known is not None and known[0] == _key(st) and known[1]:
                problem = known[1]  # rejected before (e.g. it did not build): no second try
            else:
                record, problem = self._parse(path, robot_id, st.st_size)
        except OSError as exc:
            if not self.folder.is_dir():
                raise self._unavailable(exc) from None
            if isinstance(exc, FileNotFoundError):
                return None
            problem = _reason(exc)
        if record is None:
            raise self._broken(path, problem)
        return record

    def _broken(self, path: Path, problem: str | None) -> BrokenRecord:
        robot_id = path.stem
        return BrokenRecord(
            f"robot {robot_id!r} is stored as {path} but cannot be used: {problem}; "
            f"it is skipped (DELETE /robots/{robot_id} removes it)"
        )

    def reject(self, robot_id: str, problem: str) -> BrokenRecord:
        """Mark this version of a record unusable (e.g. it does not build): skipped from now on; the error to raise."""
        path = self.folder / f"{robot_id}.json"
        log.warning("skipping robot record %s: %s", path, problem)
        try:
            self._shapes[path.name] = (_key(path.stat()), problem)
        except OSError:
            pass
        return self._broken(path, problem)

    def _problem(self, entry: os.DirEntry[str], robot_id: str, read_new: bool = True) -> str | None:
        """Why the file behind ``entry`` is unusable (None if usable), read once per version of the file."""
        st = entry.stat()
        key = _key(st)
        known = self._shapes.get(entry.name)
        if known is not None and known[0] == key:
            return known[1]
        if not read_new:
            return None
        try:
            _, problem = self._parse(Path(entry.path), robot_id, st.st_size)
        except FileNotFoundError:
            raise
        except OSError as exc:
            problem = _reason(exc)
        if problem:
            log.warning("skipping robot record %s: %s", entry.path, problem)
        self._shapes[entry.name] = (key, problem)
        return problem

    def ids(self, read_new: bool = True) -> list[str]:
        """Ids of the usable records, oldest first (503 if the folder cannot be read).

        With ``read_new=False`` files not checked yet are not read, only those
        known to be unusable are left out: a stat per file, cheap enough for ``/health``.
        """
        try:
            entries = list(os.scandir(self.folder))
        except OSError as exc:
            raise self._unavailable(exc) from None
        stamped = []
        for entry in entries:
            stem = entry.name[:-5]
            if not entry.name.endswith(".json") or entry.name.startswith(".") or not _ID.fullmatch(stem):
                continue
            try:
                if not entry.is_file() or self._problem(entry, stem, read_new):
                    continue
                stamped.append((entry.stat().st_mtime_ns, entry.name, stem))
            except OSError:  # deleted by another request or process meanwhile
                continue
        if len(self._shapes) > 2 * len(entries) + 100:  # forget files that are gone
            names = {e.name for e in entries}
            self._shapes = {k: v for k, v in self._shapes.items() if k in names}
        return [stem for _, _, stem in sorted(stamped)]

    def count(self) -> int:
        """How many records there are, less those known to be unusable; 0 if the folder cannot be read
        (see :meth:`status`). Only a stat per file: never blocks on reading records, never raises."""
        try:
            return len(self.ids(read_new=False))
        except KinserveError:
            return 0

    def status(self) -> str:
        """``"ok"``, or why the folder cannot be read or written (for ``/health``)."""
        try:
            os.scandir(self.folder).close()
        except OSError as exc:
            return f"unavailable: {self.folder}: {_reason(exc)}"
        return "ok" if os.access(self.folder, os.W_OK) else f"read-only: {self.folder}"

    # -- writing ----------------------------------------------------------------
    @contextmanager
    def _exclusive(self) -> Iterator[None]:
        """Hold the folder's lock: this process's threads and every process that shares the folder wait."""
        deadline = time.monotonic() + LOCK_TIMEOUT_S  # one deadline for the whole wait, this process's queue included
        if not self._thread_lock.acquire(timeout=LOCK_TIMEOUT_S):
            raise StoreUnavailable(f"other writers of this process held the lock {self._lock_path} for over {LOCK_TIMEOUT_S:.0f} s")
        try:
            try:
                fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise self._unwritable("lock the robot store", exc) from None
            try:
                while True:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        break
                    except BlockingIOError:
                        if time.monotonic() > deadline:
                            raise StoreUnavailable(
                                f"the lock {self._lock_path} was held by another process for over {LOCK_TIMEOUT_S:.0f} s"
                            ) from None
                        time.sleep(0.002)
                yield
            finally:
                os.close(fd)  # releases the lock
        finally:
            self._thread_lock.release()

    def write(self, record: dict[str, Any], max_records: int | None = None) -> bool:
        """Store ``record`` under ``record['id']`` atomically, unless that id is stored already.

        The record is written to a temporary file and flushed to disk; then, under
        the folder's lock, the quota is checked (:class:`StoreFull` when ``max_records``
        usable records are stored) and the file linked into place with ``os.link``,
        which fails if the name exists: of several concurrent writers exactly one
        creates the entry. Returns True when this call created it.
        """
        robot_id = record["id"]
        path = self._path(robot_id)
        if path is None:
            raise StorageError(f"robot id {robot_id!r} cannot be stored")
        payload = record_payload(record, self.max_record_bytes)
        with self._written(self.folder, payload, f"store robot {robot_id!r}") as tmp, self._exclusive():
            if path.exists():
                return False
            if max_records is not None and len(self.ids()) >= max_records:
                raise StoreFull(f"the store holds {max_records} robots, the limit (KINSERVE_MAX_ROBOTS); delete one first")
            try:
                os.link(tmp, path)
            except FileExistsError:
                return False
        self._sync_folder()
        return True

    @contextmanager
    def _written(self, folder: Path, data: bytes, what: str) -> Iterator[str]:
        """A temporary file in ``folder`` holding ``data``, written and fsynced, to link into place; removed
        afterwards. A disk that refuses, here or in the caller's block, answers 507 naming ``what``."""
        try:
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=TMP_PREFIX, suffix=TMP_SUFFIX)
        except OSError as exc:
            raise self._unwritable(what, exc) from None
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            yield tmp
        except OSError as exc:
            raise self._unwritable(what, exc) from None
        finally:
            try:
                os.unlink(tmp)
            except OSError:
                pass

    def _sync_folder(self) -> None:
        try:
            dir_fd = os.open(self.folder, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        except OSError:
            pass

    def delete(self, robot_id: str) -> bool:
        """Remove the record (usable or not); False if there is none."""
        path = self._path(robot_id)
        if path is None:
            return False
        try:
            path.unlink()
        except FileNotFoundError:
            if not self.folder.is_dir():
                raise self._unwritable(
                    f"delete robot {robot_id!r}", FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT))
                ) from None
            return False
        except OSError as exc:
            raise self._unwritable(f"delete robot {robot_id!r}", exc) from None
        self._sync_folder()
        return True

    # -- blobs (a package's mesh files) -----------------------------------------------------------------
    def _blob_folder(self, robot_id: str) -> Path | None:
        return self.folder.parent / "blobs" / robot_id if _ID.fullmatch(robot_id) and robot_id not in (".", "..") else None

    def put_blob(self, robot_id: str, digest: str, data: bytes) -> None:
        """Write ``<data_dir>/blobs/<robot_id>/<digest>`` atomically (temporary file, fsync, ``os.link``) unless
        it is there; 507 if the disk refuses."""
        folder = self._blob_folder(robot_id)
        if folder is None or not DIGEST.fullmatch(digest):
            raise StorageError(f"a file of robot {robot_id!r} cannot be stored as {digest[:80]!r}")
        path = folder / digest
        what = f"store a mesh file of robot {robot_id!r}"
        try:
            if path.is_file():
                return
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self._unwritable(what, exc) from None
        with self._written(folder, data, what) as tmp:
            try:
                os.link(tmp, path)
            except FileExistsError:
                pass

    def get_blob(self, robot_id: str, digest: str, max_bytes: int) -> bytes | None:
        folder = self._blob_folder(robot_id)
        if folder is None or not DIGEST.fullmatch(digest):
            return None
        path = folder / digest
        try:
            with open(path, "rb") as fh:
                data = fh.read(max_bytes + 1)
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise self._unavailable(exc) from None
        if len(data) > max_bytes or hashlib.sha256(data).hexdigest() != digest:
            log.warning("not using %s: its bytes are not those of its name (SHA-256) or over %d bytes", path, max_bytes)
            return None
        return data

    def delete_blobs(self, robot_id: str) -> None:
        """Remove ``<data_dir>/blobs/<robot_id>/`` and the files in it (a file that will not go is logged)."""
        folder = self._blob_folder(robot_id)
        if folder is None:
            return
        try:
            files = list(folder.iterdir())
        except OSError:
            return
        for path in files:
            try:
                path.unlink()
            except OSError as exc:
                log.warning("could not remove %s: %s", path, _reason(exc))
        try:
            folder.rmdir()
        except OSError:
            pass

    def sweep(self, grace_s: float = TMP_GRACE_S) -> int:
        """Remove temporaries older than ``grace_s`` (left by a killed writer); how many were removed."""
        removed = 0
        cutoff = time.time() - grace_s
        try:
            for path in self.folder.glob(f"{TMP_PREFIX}*{TMP_SUFFIX}"):
                try:
                    if path.stat().st_mtime < cutoff:
                        path.unlink()
                        removed += 1
                except OSError:
                    continue
        except OSError as exc:
            log.warning("could not sweep temporaries in %s: %s", self.folder, _reason(exc))
        if removed:
            log.info("removed %d stale temporary file(s) from %s", removed, self.folder)
        return removed
