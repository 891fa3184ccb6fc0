"""Robots in an S3-compatible object store (AWS S3, MinIO, SeaweedFS, Ceph RGW): ``KINSERVE_STORE=s3://bucket/prefix``.

One object ``<prefix>/robots/<id>.json`` per robot, the same JSON as a file of
the filesystem store; a robot package's mesh files are objects ``<prefix>/blobs/<id>/<sha256>`` (the SHA-256
of their bytes, checked when read back), put create-if-absent before the record and deleted after it. Ids derive from content, so a record never changes once
written: replicas can keep what they read.

* **Create-if-absent**: ``PUT`` with ``If-None-Match: *``; the store answers 412
  if the key exists, so of concurrent writers exactly one creates it. Where a
  store ignores the header, the quota lock below still serialises every
  kinserve writer and each looks (``HEAD``) before it writes; and since the id
  is a hash of the content, an overwrite would write the same bytes.
* **The quota** (``KINSERVE_MAX_ROBOTS``) holds across replicas: a writer takes
  the lock object ``<prefix>/locks/quota`` (itself a create-if-absent ``PUT``),
  looks, counts the records (a listing, page by page, up to the limit), checks
  that the lock is still its own (``HEAD``, its ETag), writes, and deletes the
  lock with ``If-Match`` on its own ETag, so it never removes another writer's.
  The lease (:attr:`S3Store.lease_s`) covers all of that: one per-call deadline
  for each call a writer makes under the lock, the listing's pages at the quota
  included; a writer that would run past it gives up (503) before it writes. A
  lock older than the lease by the store's own clock (its ``Date`` against the
  lock's ``Last-Modified``) belongs to a writer that died and is removed (by its
  ETag). A lock its writer could not delete (the store went away) is remembered
  and deleted, by its ETag, as soon as the store answers again. Only writes
  take the lock; reads never wait on it.
* **Deletes reach other replicas** within ``KINSERVE_STORE_TTL``: a replica
  trusts that a robot it has seen is stored for that long, then asks again
  (``HEAD``) before its next use; past the TTL a replica that cannot ask answers
  503 rather than compute for a robot that may be gone.
* **Errors**: a store that cannot be reached, refuses the credentials, lacks the
  bucket, answers 5xx or does not answer within ``KINSERVE_STORE_TIMEOUT`` is
  :class:`StoreUnavailable` (503, naming it); any other refusal is
  :class:`StorageError` (507). Nothing is changed by a failed call.
* **Calls run on a pool of their own** (:class:`CallPool`, ``KINSERVE_STORE_THREADS``
  threads), each waited for up to ``KINSERVE_STORE_TIMEOUT`` as a whole (its
  retry and every byte of its answer included). A call past its deadline
  answers 503 while its thread finishes in the background, still counted
  against the pool; when every thread is taken a call answers 503 with
  ``Retry-After`` (:class:`app.errors.Busy`) at once. A store that hangs or
  answers byte by byte so holds at most that many threads, and requests that
  need no store never wait for it.

Credentials and region come from the standard AWS variables (``AWS_ACCESS_KEY_ID``,
``AWS_SECRET_ACCESS_KEY``, ``AWS_SESSION_TOKEN``, ``AWS_REGION``, a web identity
token in Kubernetes…) through boto3's usual chain; ``KINSERVE_S3_ENDPOINT_URL``
points at a store other than AWS.
"""

from __future__ import annotations

import email.utils
import hashlib
import json
import logging
import math
import os
import queue
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent import futures
from concurrent.futures import Future
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from botocore.exceptions import BotoCoreError, ClientError

from ..errors import BrokenRecord, Busy, KinserveError, StorageError, StoreFull, StoreUnavailable
from ..metrics import STORE_SECONDS
from .records import _ID, DEFAULT_MAX_RECORD_BYTES, DIGEST, LOCK_TIMEOUT_S, check_record, record_payload

ATTEMPTS = 2  # tries of one store call (botocore's total_max_attempts): one retry, both within the call's deadline
# a writer holding the quota lock: the lock's own PUT, HEAD (is the record stored?), HEAD (is the lock still its
# own?) and the record's PUT, besides the listing's pages
CALLS_UNDER_LOCK = 4
LEASE_SLACK_S = 5.0  # added to a lease: what a writer's own work between its calls may take
LEASE_MARGIN_S = 2.0  # a writer finishes this long before its lease ends: the store's clock counts whole seconds
RELEASE_RETRY_S = 0.5  # how often a lock this process could not delete is tried again
DEFAULT_STORE_THREADS = 16
IDLE_THREAD_S = 30.0  # a call thread without a call this long ends

log = logging.getLogger("kinserve.store")
_UNAVAILABLE_CODES = {"SlowDown", "RequestTimeout", "ServiceUnavailable", "InternalError", "ConditionalRequestConflict"}
_CREDENTIAL_CODES = {"AccessDenied", "InvalidAccessKeyId", "SignatureDoesNotMatch", "ExpiredToken", "InvalidToken"}


class CallTimedOut(StoreUnavailable):
    """A store call that did not answer within its deadline (503); ``future`` is the call, still running."""

    def __init__(self, message: str, future: Future[Any]) -> None:
        super().__init__(message)
        self.future = future


class CallPool:
    """Threads for object-store calls: at most ``size`` calls at once, a call its caller stopped waiting for
    counted until it returns (a Python thread cannot be cancelled). Daemon threads, started as needed and ended
    after IDLE_THREAD_S without a call: a call that hangs does not hold up the process's exit."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._jobs: queue.SimpleQueue[tuple[Future[Any], Callable[[], Any]]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._busy = 0  # calls submitted and not returned
        self._threads = 0

    @property
    def busy(self) -> int:
        return self._busy

    def submit(self, job: Callable[[], Any]) -> Future[Any] | None:
        """``job()`` on a pool thread; None when ``size`` calls are running already (nothing is queued)."""
        with self._lock:
            if self._busy >= self.size:
                return None
            self._busy += 1
            if self._threads < self._busy:  # every thread has a call: one more, at most ``size`` in all
                self._threads += 1
                threading.Thread(target=self._work, name=f"kinserve-store-{self._threads}", daemon=True).start()
        future: Future[Any] = Future()
        self._jobs.put((future, job))
        return future

    def _work(self) -> None:
        while True:
            try:
                item = self._jobs.get(timeout=IDLE_THREAD_S)
            except queue.Empty:
                with self._lock:
                    if self._threads > self._busy:  # a thread for each call in flight stays
                        self._threads -= 1
                        return
                continue
            self._one(*item)
            del item  # an idle thread keeps no call alive

    def _one(self, future: Future[Any], job: Callable[[], Any]) -> None:
        try:
            result = job()
        except BaseException as exc:  # handed to the caller, as concurrent.futures does
            self._returned()
            future.set_exception(exc)
        else:
            self._returned()  # before the caller wakes: its next call finds the thread free
            future.set_result(result)

    def _returned(self) -> None:
        with self._lock:
            self._busy -= 1


@dataclass
class Held:
    """The quota lock as its writer holds it: its ETag, when it was asked for (monotonic s), and the record's PUT
    if that call is still running past its deadline (the lock is kept until it returns)."""

    etag: str
    taken: float
    landing: Future[Any] | None = None


class S3Store:
    """The object-store backend of :class:`app.registry.records.Store`; safe to share between threads."""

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
        threads: int = DEFAULT_STORE_THREADS,
        max_records: int = 1000,
        max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES,
    ) -> None:
        """``timeout``: the deadline of one call, s; ``threads``: calls at once; ``max_records``: the quota the
        lease is sized for (KINSERVE_MAX_ROBOTS)."""
        self.client = client
        self.bucket = bucket
        self.prefix = prefix.strip("/") + "/" if prefix.strip("/") else ""
        self.where = f"s3://{bucket}/{self.prefix}" + (f" at {endpoint}" if endpoint else "")
        self.ttl = ttl
        self.timeout = timeout
        self.max_records = max_records
        self._lease: float | None = None  # set: a lease other than the one the calls under the lock need
        self.max_record_bytes = max_record_bytes
        self._records = f"{self.prefix}robots/"
        self._blobs = f"{self.prefix}blobs/"
        self._lock_key = f"{self.prefix}locks/quota"
        self._seen: dict[str, float] = {}  # id → monotonic time its record was last seen in the store
        self._etags: dict[str, str] = {}  # id → ETag of the version last read
        self._broken: dict[str, tuple[str, str]] = {}  # id → (ETag, why that version is unusable)
        self._writers = threading.Lock()  # this process's writers queue here, not on the store
        self._pool = CallPool(threads)
        self._unreleased: Held | None = None  # this process's quota lock that the store did not let it delete yet
        self._releasing = threading.Lock()  # guards _unreleased and _retrying
        self._retrying = False  # a thread tries to delete _unreleased until it is gone
        self._kick = threading.Event()  # wakes that thread: a call reached the store, or the last call returned
        self._health: tuple[int, str, float] = (0, "not checked yet", 0.0)  # count, status, when (monotonic)
        self._probing = threading.Lock()
        self._probe()

    @property
    def hold_s(self) -> float:
        """Seconds a live writer may hold the quota lock: each call it makes under it, the listing's pages up to
        the quota included, at its per-call deadline, plus LEASE_SLACK_S (40 s at the defaults: 5 s per call, 1000
        robots). A writer that would run past it gives up before it writes."""
        pages = self.max_records // self.page_size + 2  # the pages up to the quota, a partial or empty last one
        return (CALLS_UNDER_LOCK + pages) * self.timeout + LEASE_SLACK_S

    @property
    def lease_s(self) -> float:
        """Seconds after which a quota lock is a dead writer's and is broken: :attr:`hold_s`, unless set."""
        return self.hold_s if self._lease is None else self._lease

    @lease_s.setter
    def lease_s(self, seconds: float) -> None:
        self._lease = seconds

    @classmethod
    def from_settings(cls, settings: Any, max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES) -> S3Store:
        """A store for ``settings.store`` = ``s3://bucket[/prefix]``, with boto3's credential chain."""
        import boto3
        from botocore.config import Config

        bucket, _, prefix = settings.store.removeprefix("s3://").partition("/")
        per_wait = settings.store_timeout / ATTEMPTS  # a connection or an answer that stalls this long is tried again in time
        config = Config(
            connect_timeout=per_wait,
            read_timeout=per_wait,
            retries={"total_max_attempts": ATTEMPTS, "mode": "standard"},  # one retry: a store that is down answers 503 quickly
            max_pool_connections=settings.store_threads,  # a connection for each call in flight
        )
        client = boto3.session.Session().client("s3", endpoint_url=settings.s3_endpoint_url, config=config)
        return cls(
            client,
            bucket,
            prefix,
            endpoint=settings.s3_endpoint_url,
            ttl=settings.store_ttl,
            timeout=settings.store_timeout,
            threads=settings.store_threads,
            max_records=settings.max_robots,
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

    def _run(self, operation: str, what: str, job: Callable[[], Any], absent: tuple[int, ...] = ()) -> Any:
        """``job()``'s answer, run on the call pool and waited for up to the deadline; None when the store answers
        one of the ``absent`` statuses. 503 (Busy, with Retry-After) at once when the pool has no free thread."""
        start = time.perf_counter()
        try:
            future = self._pool.submit(job)
            if future is None:
                retry = max(1, math.ceil(self.timeout))
                raise Busy(
                    f"could not {what}: {self._pool.size} calls to the object store {self.where} are in flight, the "
                    f"limit (KINSERVE_STORE_THREADS), each waited for at most {self.timeout:g} s "
                    f"(KINSERVE_STORE_TIMEOUT); nothing was changed, try again in {retry} s",
                    retry_after=retry,
                )
            if not futures.wait((future,), timeout=self.timeout).done:
                message = (
                    f"could not {what}: the object store {self.where} did not answer within {self.timeout:g} s "
                    f"(KINSERVE_STORE_TIMEOUT); try again"
                )
                self._down(message)
                raise CallTimedOut(message, future)
            answer = future.result()  # the call's own error, if any, is raised here
            self._reached(operation)
            return answer
        except ClientError as exc:
            self._reached(operation)
            if exc.response.get("ResponseMetadata", {}).get("HTTPStatusCode") in absent:
                return None
            raise self._error(what, exc) from None
        except (BotoCoreError, OSError) as exc:
            raise self._error(what, exc) from None
        finally:
            STORE_SECONDS.labels(operation).observe(time.perf_counter() - start)

    def _call(self, operation: str, what: str, fn: Callable[..., Any], absent: tuple[int, ...] = (), **kw: Any) -> Any:
        """``fn(Bucket=…, **kw)``'s answer (see :meth:`_run`); None when the store answers one of the ``absent`` statuses."""
        return self._run(operation, what, lambda: fn(Bucket=self.bucket, **kw), absent)

    def _put_new(self, key: str, body: bytes, operation: str, what: str) -> dict[str, Any] | None:
        """Create ``key`` unless it exists (``If-None-Match: *``); the store's answer when this call created it."""
        done: dict[str, Any] | None = self._call(
            operation, what, self.client.put_object, absent=(412,), Key=key, Body=body, IfNoneMatch="*", ContentType="application/json"
        )
        return done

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

        def fetch() -> tuple[str, int, bytes | None]:  # the GET and its body, one call under one deadline
            got = self.client.get_object(Bucket=self.bucket, Key=self._key(robot_id))
            etag, size = str(got.get("ETag", "")), int(got.get("ContentLength", 0))
            known = self._broken.get(robot_id)
            if (known is not None and known[0] == etag) or size > self.max_record_bytes:
                got["Body"].close()
                return etag, size, None
            return etag, size, got["Body"].read()

        fetched = self._run("get", what, fetch, absent=(404,))
        if fetched is None:
            self._seen.pop(robot_id, None)
            return None
        etag, size, raw_bytes = fetched
        self._seen[robot_id] = time.monotonic()
        self._etags[robot_id] = etag
        known = self._broken.get(robot_id)
        if known is not None and known[0] == etag:
            raise self._broken_error(robot_id, known[1])
        if raw_bytes is None:
            raise self.reject(robot_id, f"it is {size} bytes, over {self.max_record_bytes}")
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

    def _listing(self, stop_at: int | None = None, before_page: Callable[[], None] | None = None) -> list[tuple[Any, str]]:
        """(Last-Modified, id) of the records, less the versions known to be unusable, page by page (each page one
        call); with ``stop_at``, no further page once that many are counted. ``before_page()`` runs before each."""
        stamped: list[tuple[Any, str]] = []
        pages = iter(
            self.client.get_paginator("list_objects_v2").paginate(
                Bucket=self.bucket, Prefix=self._records, PaginationConfig={"PageSize": self.page_size}
            )
        )
        while stop_at is None or len(stamped) < stop_at:
            if before_page is not None:
                before_page()
            page = self._run("list", "list the robots", lambda: next(pages, None))
            if page is None:
                break
            for item in page.get("Contents", ()):
                name = str(item["Key"])[len(self._records) :]
                stem = name[:-5]
                if not name.endswith(".json") or not _ID.fullmatch(stem):
                    continue
                broken = self._broken.get(stem)
                if broken is not None and broken[0] == item.get("ETag"):
                    continue
                stamped.append((item["LastModified"], stem))
        return stamped

    def ids(self) -> list[str]:
        """Ids of the records, oldest first, less the versions known to be unusable; the listing pages through the bucket."""
        asked = time.monotonic()  # what the listing shows was true when it was asked
        stamped = self._listing()
        self._health = (len(stamped), "ok", time.monotonic())
        for _, stem in stamped:  # seen: GET /robots need not ask again for each
            self._seen[stem] = max(self._seen.get(stem, asked), asked)
        return [stem for _, stem in sorted(stamped)]

    def _probe(self) -> None:
        try:
            self.ids()
        except KinserveError:
            pass  # _down recorded why (a full call pool records nothing: the last status stands)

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

    # -- the quota lock ----------------------------------------------------------------------------------------------
    @contextmanager
    def _quota_lock(self) -> Iterator[Held]:
        """Hold the lock object: every writer of every replica sharing the bucket waits (503 after LOCK_TIMEOUT_S).
        On the way out it is deleted by its ETag; if the store does not let it be, it is remembered and deleted as
        soon as the store answers again (:meth:`_retry_release`)."""
        deadline = time.monotonic() + LOCK_TIMEOUT_S  # one deadline for the whole wait, this process's queue included
        if not self._writers.acquire(timeout=LOCK_TIMEOUT_S):
            raise StoreUnavailable(f"other writers of this replica held the quota lock of {self.where} for over {LOCK_TIMEOUT_S:.0f} s; try again")
        try:
            self._release_left_lock()
            owner = json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "token": uuid.uuid4().hex}).encode()
            etag = f'"{hashlib.md5(owner, usedforsecurity=False).hexdigest()}"'  # a single PUT's ETag, if the store does not say
            pause = 0.005
            while True:
                taken = time.monotonic()  # the lease runs from no earlier than this
                try:
                    done = self._put_new(self._lock_key, owner, "lock", "lock the robot store")
                except StoreUnavailable as exc:  # the lock may have been created all the same: delete it once we can
                    self._remember(Held(etag, taken, exc.future if isinstance(exc, CallTimedOut) else None))
                    raise
                if done is not None:
                    break
                self._break_stale_lock()
                if time.monotonic() > deadline:
                    raise StoreUnavailable(
                        f"the quota lock s3://{self.bucket}/{self._lock_key} was held by another replica for over "
                        f"{LOCK_TIMEOUT_S:.0f} s (a lock is broken {self.lease_s:.0f} s after it was taken); try again"
                    )
                time.sleep(pause)
                pause = min(2 * pause, 0.1)
            held = Held(str(done.get("ETag") or etag), taken)
            try:
                yield held
            finally:
                self._release(held)
        finally:
            self._writers.release()

    def _release(self, held: Held) -> None:
        """Delete the lock if it is still ``held``'s (If-Match), now, or once the store or the record's PUT allow."""
        if held.landing is not None and not held.landing.done():  # the record may yet be stored: keep the lock till then
            self._remember(held)
            return
        try:
            self._delete_lock(held)
        except KinserveError as exc:  # the store went away (or every call thread is taken): delete it when it answers
            log.warning("could not release the quota lock s3://%s/%s (retried as soon as the store answers): %s", self.bucket, self._lock_key, exc)
            self._remember(held)

    def _delete_lock(self, held: Held) -> None:
        """Delete the quota lock if its ETag is still ``held``'s: a lock another writer has taken since stays."""
        self._call("unlock", "release the quota lock", self.client.delete_object, absent=(404, 412), Key=self._lock_key, IfMatch=held.etag)
        with self._releasing:
            if self._unreleased is held:
                self._unreleased = None

    def _remember(self, held: Held) -> None:
        """Keep ``held`` to delete later, tried every RELEASE_RETRY_S and at once whenever a call reaches the store."""
        with self._releasing:
            self._unreleased = held
            start = not self._retrying
            self._retrying = True
        if held.landing is not None:
            held.landing.add_done_callback(lambda _: self._kick.set())
        if start:
            threading.Thread(target=self._retry_release, name="kinserve-store-unlock", daemon=True).start()

    def _reached(self, operation: str) -> None:
        """A call was answered by the store: a lock left behind can be deleted now."""
        if self._unreleased is not None and operation != "unlock":
            self._kick.set()

    def _retry_release(self) -> None:
        while True:
            self._kick.wait(RELEASE_RETRY_S)
            self._kick.clear()
            with self._releasing:
                held = self._unreleased
                if held is None:
                    self._retrying = False
                    return
            age = time.monotonic() - held.taken
            if held.landing is not None and not held.landing.done() and age < self.lease_s:
                continue  # the record's PUT still runs: the lock stays until it returns (or its lease ends)
            if age > 2 * self.lease_s + LOCK_TIMEOUT_S:  # long broken by other writers as a dead writer's, if still there
                with self._releasing:
                    if self._unreleased is held:
                        self._unreleased = None
                continue
            try:
                self._delete_lock(held)
                log.info("released the quota lock s3://%s/%s left %.1f s ago", self.bucket, self._lock_key, age)
            except KinserveError:
                continue

    def _release_left_lock(self) -> None:
        """Before taking the lock: delete the one this process left (its own ETag only), or answer 503."""
        held = self._unreleased
        if held is None:
            return
        if held.landing is not None and not held.landing.done() and time.monotonic() - held.taken < self.lease_s:
            raise StoreUnavailable(
                f"an earlier write of this replica to the object store {self.where} has not returned yet and keeps the "
                f"quota lock (at most {self.lease_s:.0f} s, KINSERVE_STORE_TIMEOUT); try again"
            )
        self._delete_lock(held)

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

    def _in_lease(self, held: Held, calls: int) -> None:
        """503 unless ``calls`` more calls, each at its deadline, end LEASE_MARGIN_S before the writer's lease does."""
        elapsed = time.monotonic() - held.taken
        if elapsed + calls * self.timeout > self.hold_s - LEASE_MARGIN_S:
            raise StoreUnavailable(
                f"a write to the object store {self.where} held the quota lock for {elapsed:.1f} s, too close to its "
                f"{self.hold_s:.0f} s lease (KINSERVE_STORE_TIMEOUT, KINSERVE_MAX_ROBOTS) to finish within it; "
                "nothing was stored, try again"
            )

    def _still_held(self, held: Held) -> None:
        """503 unless the lock is still ``held``'s (another writer may have broken it) and its lease has time for the
        record's PUT."""
        head = self._call("head", "check the quota lock", self.client.head_object, absent=(404,), Key=self._lock_key)
        if head is None or str(head.get("ETag")) != held.etag:
            raise StoreUnavailable(
                f"the quota lock s3://{self.bucket}/{self._lock_key} was taken over by another writer while this one "
                f"counted the robots (its lease is {self.lease_s:.0f} s); nothing was stored, try again"
            )
        self._in_lease(held, 1)

    # -- writing -----------------------------------------------------------------------------------------------------
    def write(self, record: dict[str, Any], max_records: int | None = None) -> bool:
        robot_id = record["id"]
        if not _ID.fullmatch(robot_id):
            raise StorageError(f"robot id {robot_id!r} cannot be stored")
        payload = record_payload(record, self.max_record_bytes)
        with self._quota_lock() as held:
            if self.exists(robot_id, fresh=True):  # not from memory: another replica may have deleted it
                return False
            if max_records is not None:
                # the count, no further than the quota; each page only while the lease has time for it and the rest
                counted = self._listing(stop_at=max_records, before_page=lambda: self._in_lease(held, 3))
                if len(counted) >= max_records:
                    raise StoreFull(f"the store holds {max_records} robots, the limit (KINSERVE_MAX_ROBOTS); delete one first")
            self._still_held(held)
            try:
                created = self._put_new(self._key(robot_id), payload, "put", f"store robot {robot_id!r}") is not None
            except CallTimedOut as exc:
                held.landing = exc.future  # it may yet be stored: the lock is kept until it returns
                raise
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

    # -- blobs (a package's mesh files) ------------------------------------------------------------------------------
    def _blob_key(self, robot_id: str, digest: str) -> str | None:
        return f"{self._blobs}{robot_id}/{digest}" if _ID.fullmatch(robot_id) and DIGEST.fullmatch(digest) else None

    def put_blob(self, robot_id: str, digest: str, data: bytes) -> None:
        """``PUT <prefix>/blobs/<robot_id>/<digest>`` with ``If-None-Match: *`` (412: stored already, the same
        bytes); one call under KINSERVE_STORE_TIMEOUT."""
        key = self._blob_key(robot_id, digest)
        if key is None:
            raise StorageError(f"a file of robot {robot_id!r} cannot be stored as {digest[:80]!r}")
        self._call(
            "put", f"store a mesh file of robot {robot_id!r}", self.client.put_object, absent=(412,),
            Key=key, Body=data, IfNoneMatch="*", ContentType="application/octet-stream",
        )  # fmt: skip

    def get_blob(self, robot_id: str, digest: str, max_bytes: int) -> bytes | None:
        key = self._blob_key(robot_id, digest)
        if key is None:
            return None

        def fetch() -> bytes | None:  # the GET and its body, one call under one deadline
            got = self.client.get_object(Bucket=self.bucket, Key=key)
            if int(got.get("ContentLength", 0)) > max_bytes:
                got["Body"].close()
                return None
            return bytes(got["Body"].read(max_bytes + 1))

        data: bytes | None = self._run("get", f"read a mesh file of robot {robot_id!r}", fetch, absent=(404,))
        if data is None:
            return None
        if len(data) > max_bytes or hashlib.sha256(data).hexdigest() != digest:
            log.warning("not using s3://%s/%s: its bytes are not those of its name (SHA-256) or over %d bytes", self.bucket, key, max_bytes)
            return None
        return data

    def delete_blobs(self, robot_id: str) -> None:
        """Delete every object under ``<prefix>/blobs/<robot_id>/`` (a listing, then one call per object)."""
        if not _ID.fullmatch(robot_id):
            return
        folder = f"{self._blobs}{robot_id}/"
        pages = iter(
            self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=folder, PaginationConfig={"PageSize": self.page_size})
        )
        keys: list[str] = []
        while True:
            page = self._run("list", f"list the mesh files of robot {robot_id!r}", lambda: next(pages, None))
            if page is None:
                break
            keys += [str(item["Key"]) for item in page.get("Contents", ())]
        for key in keys:
            self._call("delete", f"delete a mesh file of robot {robot_id!r}", self.client.delete_object, absent=(404,), Key=key)
