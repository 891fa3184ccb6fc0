"""What every robot store holds and checks: the :class:`Store` protocol, record ids and blob names, what makes a
stored record usable, and a record's bytes. The backends import it: :mod:`app.registry.store` (a folder) and
:mod:`app.registry.s3store` (an object store); :func:`app.registry.registry.open_store` picks one."""

from __future__ import annotations

import json
import re
from typing import Any, Protocol

from ..errors import BrokenRecord, TooLarge

_ID = re.compile(r"[A-Za-z0-9_.-]{1,80}")  # used with fullmatch
DIGEST = re.compile(r"[0-9a-f]{64}")  # a blob's name: the SHA-256 of its bytes, hex; used with fullmatch
KINDS = ("builtin", "urdf", "dh")
LOCK_TIMEOUT_S = 10.0  # longest wait for the quota lock before answering 503
DEFAULT_MAX_RECORD_BYTES = 64 << 20


def check_record(raw: Any, robot_id: str) -> str | None:
    """Why ``raw`` (a parsed record stored as ``<robot_id>.json``) is not a usable record, or None if it is."""
    if not isinstance(raw, dict):
        return f"it is a JSON {type(raw).__name__}, not an object"
    if raw.get("id") != robot_id:
        return f"its id {str(raw.get('id'))[:100]!r} differs from its file name"
    kind = raw.get("kind")
    if kind not in KINDS:
        return f"unknown kind {str(kind)[:100]!r} (expected one of {', '.join(KINDS)})"
    if "content" not in raw:
        return "it has no content"
    content = raw["content"]
    for key in ("name", "tip_frame"):
        if raw.get(key) is not None and not isinstance(raw[key], str):
            return f"its {key} is not a string"
    if kind == "builtin" and content != robot_id:
        return "a builtin record's content must be its id"
    if kind == "urdf" and not (isinstance(content, str) and robot_id.startswith("urdf-")):
        return "a urdf record needs text content and an id starting with 'urdf-'"
    if kind == "dh" and not (isinstance(content, dict) and robot_id.startswith("dh-")):
        return "a dh record needs an object as content and an id starting with 'dh-'"
    return None


def record_payload(record: dict[str, Any], max_record_bytes: int) -> bytes:
    """``record`` as the bytes a store writes; 413 when they are more than the store reads back (such a record
    would be stored and then refused on every read: the robot lost at the next restart)."""
    payload = json.dumps(record, sort_keys=True).encode("utf-8")
    if len(payload) > max_record_bytes:
        raise TooLarge(
            f"robot {record['id']!r} would be stored as {len(payload)} bytes, over the {max_record_bytes} a stored "
            "record may have (from KINSERVE_MAX_URDF_BYTES and the name and count limits); send a smaller URDF or SRDF"
        )
    return payload


class Store(Protocol):
    """Immutable JSON records keyed by robot id (ids derive from content, so a record never changes).

    Errors are :class:`StoreUnavailable` (503: try again), :class:`StorageError` (507: nothing changed),
    :class:`StoreFull` (409) and :class:`BrokenRecord` (404 naming the reason); never a bare ``OSError``.
    """

    backend: str  # "dir" or "s3": the label of this store's metrics

    def known(self, robot_id: str) -> bool | None:
        """Whether the record exists as far as can be told without a network round trip (a stat at most):
        True, False, or None when only the store can tell (then :meth:`exists` asks it); never raises."""
        ...

    def exists(self, robot_id: str, fresh: bool = False) -> bool:
        """Whether the record exists (usable or not); may ask the store. ``fresh``: ask it, whatever this process
        remembers (before a write: another replica may have deleted the record since)."""
        ...

    def read(self, robot_id: str) -> dict[str, Any] | None:
        """The record, None if absent; :class:`BrokenRecord` if unusable."""
        ...

    def reject(self, robot_id: str, problem: str) -> BrokenRecord:
        """Mark this version of a record unusable (skipped from now on); the error to raise."""
        ...

    def ids(self) -> list[str]:
        """Ids of the usable records, oldest first."""
        ...

    def count(self) -> int:
        """How many records there are (for ``/health``): cheap, never raises (0 when unknown)."""
        ...

    def status(self) -> str:
        """``"ok"`` or why the store cannot be used (for ``/health``): cheap, never raises."""
        ...

    def write(self, record: dict[str, Any], max_records: int | None = None) -> bool:
        """Create the record unless its id is stored; True when this call created it (:class:`StoreFull` at the quota)."""
        ...

    def delete(self, robot_id: str) -> bool:
        """Remove the record (usable or not); False if there was none."""
        ...

    def put_blob(self, robot_id: str, digest: str, data: bytes) -> None:
        """Store a file of robot ``robot_id`` (a package's mesh) as ``digest``, the SHA-256 of ``data`` (hex),
        unless it is stored already (create-if-absent: the same digest is the same bytes)."""
        ...

    def get_blob(self, robot_id: str, digest: str, max_bytes: int) -> bytes | None:
        """The bytes stored as ``digest`` for ``robot_id``; None when absent, over ``max_bytes`` or not the bytes
        of that digest (a damaged blob is logged and never used)."""
        ...

    def delete_blobs(self, robot_id: str) -> None:
        """Remove every blob stored for ``robot_id`` (after its record)."""
        ...
