"""Robots in an S3-compatible object store (AWS S3, MinIO, SeaweedFS, Ceph RGW): ``KINSERVE_STORE=s3://bucket/prefix``.

One object ``<prefix>/robots/<id>.json`` per robot, the same JSON as a file of
the filesystem store. Ids derive from content, so a record never changes once
written: replicas can keep what they read.

* **Create-if-absent**: ``PUT`` with ``If-None-Match: *``; the store answers 412
  if the key exists, so of concurrent writers exactly one creates it. Where a
  store ignores the header, the quota lock below still serialises every
  kinserve writer and each looks (``HEAD``) before it writes; and since the id
  is a hash of the content, an overwrite would write the same bytes.
* **The quota** (``KINSERVE_MAX_ROBOTS``) holds across replicas: a writer takes
  the lock object ``<prefix>/locks/quota`` (itself a create-if-absent ``PUT``),
  looks, counts the records (a listing, page by page), writes, and deletes the
  lock. A lock older than :attr:`S3Store.lease_s` by the store's own clock (its
  ``Date`` against the lock's ``Last-Modified``) belongs to a writer that died
  and is removed. Only writes take the lock; reads never wait on it.
* **Deletes reach other replicas** within ``KINSERVE_STORE_TTL``: a replica
  trusts that a robot it has seen is stored for that long, then asks again
  (``HEAD``) before its next use; past the TTL a replica that cannot ask answers
  503 rather than compute for a robot that may be gone.
* **Errors**: a store that cannot be reached, refuses the credentials, lacks the
  bucket or answers 5xx is :class:`StoreUnavailable` (503, naming it); any other
  refusal is :class:`StorageError` (507). Nothing is changed by a failed call.

Credentials and region come from the standard AWS variables (``AWS_ACCESS_KEY_ID``,
``AWS_SECRET_ACCESS_KEY``, ``AWS_SESSION_TOKEN``, ``AWS_REGION``, a web identity
token in Kubernetes…) through boto3's usual chain; ``KINSERVE_S3_ENDPOINT_URL``
points at a store other than AWS.
"""

from __future__ import annotations

import email.utils
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from botocore.exceptions import BotoCoreError, ClientError

from ..errors import BrokenRecord, KinserveError, StorageError, StoreFull, StoreUnavailable
from ..metrics import STORE_SECONDS
from .store import _ID, DEFAULT_MAX_RECORD_BYTES, LOCK_TIMEOUT_S, check_record

ATTEMPTS = 2  # tries of one store call (botocore's total_max_attempts): one retry, then 503
CALLS_UNDER_LOCK = 3  # a writer holding the quota lock: HEAD (is it stored?), the listing (count), the PUT

log = logging.getLogger("kinserve.store")
_UNAVAILABLE_CODES = {"SlowDown", "RequestTimeout", "ServiceUnavailable", "InternalError", "ConditionalRequestConflict"}
_CREDENTIAL_CODES = {"AccessDenied", "InvalidAccessKeyId", "SignatureDoesNotMatch", "ExpiredToken", "InvalidToken"}


class S3Store:
    """The object-store backend of :class:`app.registry.store.Store`; safe to share between threads."""

    backend = "s3"
    page_size = 1000  # keys per listing page (the S3 maximum)

    def __init__(
        self,
        client: Any,
        bucket: str,
        prefix: str = "",
        *,
        endpoint: str | None = None,
        ttl: float = 5.0,
        timeout: float = 5.0,
        max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES,
    ) -> None:
        self.client = client
        self.bucket = bucket
        self.prefix = prefix.strip("/") + "/" if prefix.strip("/") else ""
        self.where = f"s3://{bucket}/{self.prefix}" + (f" at {endpoint}" if endpoint else "")
        self.ttl = ttl
        # a live writer holding the lock makes CALLS_UNDER_LOCK calls, each tried ATTEMPTS times with a connect and
        # a read timeout: only a lock older than all of that (65 s at the default 5 s) is a dead writer's
        self.lease_s = CALLS_UNDER_LOCK * ATTEMPTS * 2 * timeout + 5
        self.max_record_bytes = max_record_bytes
        self._records = f"{self.prefix}robots/"
        self._lock_key = f"{self.prefix}locks/quota"
        self._seen: dict[str, float] = {}  # id → monotonic time its record was last seen in the store
        self._etags: dict[str, str] = {}  # id → ETag of the version last read
        self._broken: dict[str, tuple[str, str]] = {}  # id → (ETag, why that version is unusable)
        self._writers = threading.Lock()  # this process's writers queue here, not on the store
        self._health: tuple[int, str, float] = (0, "not checked yet", 0.0)  # count, status, when (monotonic)
        self._probing = threading.Lock()
        self._probe()

    @classmethod
    def from_settings(cls, settings: Any, max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES) -> S3Store:
        """A store for ``settings.store`` = ``s3://bucket[/prefix]``, with boto3's credential chain."""
        import boto3
        from botocore.config import Config

        bucket, _, prefix = settings.store.removeprefix("s3://").partition("/")
        config = Config(
            connect_timeout=settings.store_timeout,
            read_timeout=settings.store_timeout,
            retries={"total_max_attempts": ATTEMPTS, "mode": "standard"},  # one retry: a store that is down answers 503 quickly
            max_pool_connections=32,
        )
        client = boto3.session.Session().client("s3", endpoint_url=settings.s3_endpoint_url, config=config)
        return cls(
            client,
            bucket,
            prefix,
            endpoint=settings.s3_endpoint_url,
            ttl=settings.store_ttl,
            timeout=settings.store_timeout,
            max_record_bytes=max_record_bytes,
        )

    # -- calls and their errors --------------------------------------------------------------------------------------
    def _error(self, what: str, exc: Exception) -> KinserveError:
        if isinstance(exc, ClientError):
            code = str(exc.response.get("Error", {}).get("Code", "?"))
            status = int(exc.response.get("ResponseMetadata", {}).get("HTTPStatusCode", 0) or 0)
            if code == "NoSuchBucket":
                return self._down(f"could not {what}: the bucket {self.bucket!r} does not exist in the object store {self.where} (KINSERVE_STORE)")
            if code in _CREDENTIAL_CODES or status in (401, 403):
                return self._down(
                    f"could not {what}: the object store {self.where} refused the credentials ({status} {code}); "
                    "check AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY"
                )
            if status >= 500 or code in _UNAVAILABLE_CODES:
                return self._down(f"could not {what}: the object store {self.where} answered {status} {code}; nothing was changed, try again")
            message = str(exc.response.get("Error", {}).get("Message", ""))[:200]
            return StorageError(f"could not {what} in the object store {self.where}: {status} {code} {message}; nothing was changed")
        return self._down(
            f"could not {what}: the object store {self.where} cannot be reached: {str(exc)[:300]}; nothing was changed, "
            "try again once it is back (KINSERVE_STORE, KINSERVE_S3_ENDPOINT_URL)"
        )

    def _down(self, message: str) -> StoreUnavailable:
        self._health = (self._health[0], f"unavailable: {message}", time.monotonic())
        return StoreUnavailable(message)

    def _call(self, operation: str, what: str, fn: Callable[..., Any], absent: tuple[int, ...] = (), **kw: Any) -> Any:
        """``fn(Bucket=…, **kw)``'s answer; None when the store answers one of the ``absent`` statuses."""
        start = time.perf_counter()
        try:
            return fn(Bucket=self.bucket, **kw)
        except ClientError as exc:
            if exc.response.get("ResponseMetadata", {}).get("HTTPStatusCode") in absent:
                return None
            raise self._error(what, exc) from None
        except (BotoCoreError, OSError) as exc:
            raise self._error(what, exc) from None
        finally:
            STORE_SECONDS.labels(operation).observe(time.perf_counter() - start)

    def _put_new(self, key: str, body: bytes, operation: str, what: str) -> bool:
        """Create ``key`` unless it exists (``If-None-Match: *``); True when this call created it."""
        done = self._call(
            operation, what, self.client.put_object, absent=(412,), Key=key, Body=body, IfNoneMatch="*", ContentType="application/json"
        )
        return done is not None

    def _key(self, robot_id: str) -> str:
        return f"{self._records}{robot_id}.json"

    # -- reading -----------------------------------------------------------------------------------------------------
    def known(self, robot_id: str) -> bool | None:
        """True within the TTL of the last time the store showed the record; else None (ask the store)."""
        seen = self._seen.get(robot_id)
        return True if seen is not None and time.monotonic() - seen < self.ttl else None

    def exists(self, robot_id: str, fresh: bool = False) -> bool:
        """Whether the record exists: True within the TTL of having seen it (unless ``fresh``), else a HEAD."""
        if not _ID.fullmatch(robot_id):
            return False
        if not fresh and self.known(robot_id):
            return True
        head = self._call("head", f"look up robot {robot_id!r}", self.client.head_object, absent=(404,), Key=self._key(robot_id))
        if head is None:
            self._seen.pop(robot_id, None)
            return False
        self._seen[robot_id] = time.monotonic()
        return True

    def read(self, robot_id: str) -> dict[str, Any] | None:
        if not _ID.fullmatch(robot_id):
            return None
        what = f"read robot {robot_id!r}"
        got = self._call("get", what, self.client.get_object, absent=(404,), Key=self._key(robot_id))
        if got is None:
            self._seen.pop(robot_id, None)
            return None
        etag, size = str(got.get("ETag", "")), int(got.get("ContentLength", 0))
        self._seen[robot_id] = time.monotonic()
        self._etags[robot_id] = etag
        known = self._broken.get(robot_id)
        if known is not None and known[0] == etag:
            got["Body"].close()
            raise self._broken_error(robot_id, known[1])
        if size > self.max_record_bytes:
            got["Body"].close()
            raise self.reject(robot_id, f"it is {size} bytes, over {self.max_record_bytes}")
        try:
            raw_bytes = got["Body"].read()
        except (BotoCoreError, OSError) as exc:
            raise self._error(what, exc) from None
        try:
            raw = json.loads(raw_bytes)
        except (ValueError, RecursionError) as exc:
            raise self.reject(robot_id, f"it does not parse: {type(exc).__name__}: {str(exc)[:200]}") from None
        problem = check_record(raw, robot_id)
        if problem:
            raise self.reject(robot_id, problem)
        return raw  # type: ignore[no-any-return]

    def _broken_error(self, robot_id: str, problem: str) -> BrokenRecord:
        return BrokenRecord(
            f"robot {robot_id!r} is stored as s3://{self.bucket}/{self._key(robot_id)} but cannot be used: {problem}; "
            f"it is skipped (DELETE /robots/{robot_id} removes it)"
        )

    def reject(self, robot_id: str, problem: str) -> BrokenRecord:
        log.warning("skipping robot record s3://%s/%s: %s", self.bucket, self._key(robot_id), problem)
        self._broken[robot_id] = (self._etags.get(robot_id, ""), problem)
        return self._broken_error(robot_id, problem)

    def ids(self) -> list[str]:
        """Ids of the records, oldest first, less the versions known to be unusable; the listing pages through the bucket."""
        stamped = []
        start, asked = time.perf_counter(), time.monotonic()  # what the listing shows was true when it was asked
        try:
            pages = self.client.get_paginator("list_objects_v2").paginate(
                Bucket=self.bucket, Prefix=self._records, PaginationConfig={"PageSize": self.page_size}
            )
            for page in pages:
                for item in page.get("Contents", ()):
                    name = str(item["Key"])[len(self._records) :]
                    stem = name[:-5]
                    if not name.endswith(".json") or not _ID.fullmatch(stem):
                        continue
                    broken = self._broken.get(stem)
                    if broken is not None and broken[0] == item.get("ETag"):
                        continue
                    stamped.append((item["LastModified"], stem))
        except ClientError as exc:
            raise self._error("list the robots", exc) from None
        except (BotoCoreError, OSError) as exc:
            raise self._error("list the robots", exc) from None
        finally:
            STORE_SECONDS.labels("list").observe(time.perf_counter() - start)
        self._health = (len(stamped), "ok", time.monotonic())
        for _, stem in stamped:  # seen: GET /robots need not ask again for each
            self._seen[stem] = max(self._seen.get(stem, asked), asked)
        return [stem for _, stem in sorted(stamped)]

    def _probe(self) -> None:
        try:
            self.ids()
        except KinserveError:
            pass  # _down recorded why

    def _fresh_health(self) -> tuple[int, str]:
        """The last known count and status; a listing in the background refreshes them once older than the TTL."""
        count, status, at = self._health
        if time.monotonic() - at > max(self.ttl, 1.0) and self._probing.acquire(blocking=False):

            def probe() -> None:
                try:
                    self._probe()
                finally:
                    self._probing.release()

            threading.Thread(target=probe, name="kinserve-store-probe", daemon=True).start()
        return count, status

    def count(self) -> int:
        count, status = self._fresh_health()
        return count if status == "ok" else 0

    def status(self) -> str:
        return self._fresh_health()[1]

    # -- writing -----------------------------------------------------------------------------------------------------
    @contextmanager
    def _quota_lock(self) -> Iterator[None]:
        """Hold the lock object: every writer of every replica sharing the bucket waits (503 after LOCK_TIMEOUT_S)."""
        deadline = time.monotonic() + LOCK_TIMEOUT_S  # one deadline for the whole wait, this process's queue included
        if not self._writers.acquire(timeout=LOCK_TIMEOUT_S):
            raise StoreUnavailable(f"other writers of this replica held the quota lock of {self.where} for over {LOCK_TIMEOUT_S:.0f} s; try again")
        try:
            owner = json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "token": uuid.uuid4().hex}).encode()
            pause = 0.005
            while not self._put_new(self._lock_key, owner, "lock", "lock the robot store"):
                self._break_stale_lock()
                if time.monotonic() > deadline:
                    raise StoreUnavailable(
                        f"the quota lock s3://{self.bucket}/{self._lock_key} was held by another replica for over "
                        f"{LOCK_TIMEOUT_S:.0f} s (a lock is broken {self.lease_s:.0f} s after it was taken); try again"
                    )
                time.sleep(pause)
                pause = min(2 * pause, 0.1)
            try:
                yield
            finally:
                try:
                    self.client.delete_object(Bucket=self.bucket, Key=self._lock_key)
                except (ClientError, BotoCoreError, OSError) as exc:  # it expires after lease_s
                    log.warning("could not release the quota lock s3://%s/%s: %s", self.bucket, self._lock_key, exc)
        finally:
            self._writers.release()

    def _break_stale_lock(self) -> None:
        head = self._call("head", "look at the quota lock", self.client.head_object, absent=(404,), Key=self._lock_key)
        if head is None:
            return
        date = head.get("ResponseMetadata", {}).get("HTTPHeaders", {}).get("date")
        if not date or "LastModified" not in head:
            return
        age = (email.utils.parsedate_to_datetime(date) - head["LastModified"]).total_seconds()
        if age > self.lease_s:
            log.warning("removing the quota lock s3://%s/%s: taken %.0f s ago by a writer that did not finish", self.bucket, self._lock_key, age)
            self._call("unlock", "remove a stale quota lock", self.client.delete_object, absent=(404, 412), Key=self._lock_key, IfMatch=head["ETag"])

    def write(self, record: dict[str, Any], max_records: int | None = None) -> bool:
        robot_id = record["id"]
        if not _ID.fullmatch(robot_id):
            raise StorageError(f"robot id {robot_id!r} cannot be stored")
        payload = json.dumps(record, sort_keys=True).encode("utf-8")
        with self._quota_lock():
            if self.exists(robot_id, fresh=True):  # not from memory: another replica may have deleted it
                return False
            if max_records is not None and len(self.ids()) >= max_records:
                raise StoreFull(f"the store holds {max_records} robots, the limit (KINSERVE_MAX_ROBOTS); delete one first")
            created = self._put_new(self._key(robot_id), payload, "put", f"store robot {robot_id!r}")
        self._seen[robot_id] = time.monotonic()
        return created

    def delete(self, robot_id: str) -> bool:
        if not _ID.fullmatch(robot_id):
            return False
        what = f"delete robot {robot_id!r}"
        existed = self.exists(robot_id, fresh=True)  # ask the store, not the memory of it
        if existed:
            self._call("delete", what, self.client.delete_object, Key=self._key(robot_id))
        self._seen.pop(robot_id, None)
        self._broken.pop(robot_id, None)
        self._etags.pop(robot_id, None)
        return existed
