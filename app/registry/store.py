"""Robots on disk: one JSON record per robot under ``<data_dir>/robots/``.

Writes are atomic (a temporary file in the same folder, fsync, then ``os.link``),
so a crash or a full disk never leaves a partial record; a record that does not
parse is skipped with a warning. Several processes may share the folder: every
lookup goes to the disk, the folder is the single source of truth.
"""

from __future__ import annotations

import json
import logging
import os
import re
import tempfile
from pathlib import Path
from typing import Any

from ..errors import KinserveError

log = logging.getLogger("kinserve.store")
_ID = re.compile(r"^[A-Za-z0-9_.-]{1,80}$")


class StorageError(KinserveError):
    """The data directory could not be written (disk full, read-only): nothing was stored."""

    status_code = 507


class RobotStore:
    """Atomic JSON records keyed by robot id."""

    def __init__(self, data_dir: Path) -> None:
        self.folder = Path(data_dir) / "robots"
        self.folder.mkdir(parents=True, exist_ok=True)

    def _path(self, robot_id: str) -> Path | None:
        return self.folder / f"{robot_id}.json" if _ID.match(robot_id) else None

    def exists(self, robot_id: str) -> bool:
        path = self._path(robot_id)
        return path is not None and path.is_file()

    def read(self, robot_id: str) -> dict[str, Any] | None:
        """The record, or None if absent or corrupt (corrupt ones are logged)."""
        path = self._path(robot_id)
        if path is None:
            return None
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            log.warning("skipping unreadable robot record %s: %s", path, exc)
            return None
        if not isinstance(record, dict) or record.get("id") != robot_id or "kind" not in record:
            log.warning("skipping malformed robot record %s", path)
            return None
        return record

    def ids(self) -> list[str]:
        """Stored ids, oldest first."""
        stamped = []
        for p in self.folder.glob("*.json"):
            if not _ID.match(p.stem) or p.name.startswith("."):
                continue
            try:
                stamped.append((p.stat().st_mtime_ns, p.name, p.stem))
            except FileNotFoundError:  # deleted by another request or process meanwhile
                continue
        return [stem for _, _, stem in sorted(stamped)]

    def count(self) -> int:
        return len(self.ids())

    def write(self, record: dict[str, Any]) -> bool:
        """Store ``record`` under ``record['id']`` atomically, unless that id is stored already.

        The record is written to a temporary file, flushed to disk, then linked
        into place with ``os.link``, which fails if the name exists: of several
        concurrent writers (threads or processes) exactly one creates the entry.
        Returns True when this call created it.
        """
        path = self._path(record["id"])
        if path is None:
            raise StorageError(f"robot id {record['id']!r} cannot be stored")
        payload = json.dumps(record, sort_keys=True).encode("utf-8")
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".tmp-", suffix=".partial")
        created = True
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(payload)
                fh.flush()
                os.fsync(fh.fileno())
            try:
                os.link(tmp, path)
            except FileExistsError:
                created = False
        except OSError as exc:
            raise StorageError(f"could not store robot {record['id']!r} in {self.folder}: {exc.strerror or exc}") from None
        finally:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        try:
            dir_fd = os.open(self.folder, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        except OSError:
            pass
        return created

    def delete(self, robot_id: str) -> bool:
        path = self._path(robot_id)
        if path is None:
            return False
        try:
            path.unlink()
            return True
        except FileNotFoundError:
            return False
