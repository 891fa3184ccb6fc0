"""A thread-safe LRU cache bounded in bytes, which builds each missing key once at a time."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

V = TypeVar("V")


@dataclass
class _Flight:
    """The build of one key: whoever holds ``lock`` builds, the others wait and then find it cached."""

    lock: threading.RLock = field(default_factory=threading.RLock)  # re-entrant: a build may look up its own key
    waiters: int = 0


class ByteLRU(Generic[V]):
    """Values by key, least recently used evicted first once their sizes sum over ``max_bytes``.

    ``size_of(value)`` gives a value's bytes; it may raise to refuse a value
    (nothing is cached then). A value bigger than the budget on its own is
    cached alone and evicted by the next insertion. ``on_change()``, if given, is
    called (outside the lock) after a value was cached, evicted or discarded.
    """

    def __init__(self, max_bytes: int, size_of: Callable[[V], int], on_change: Callable[[], None] | None = None) -> None:
        self.max_bytes = max_bytes
        self._size_of = size_of
        self._on_change = on_change
        self._entries: OrderedDict[str, tuple[V, int]] = OrderedDict()
        self._total = 0
        self._lock = threading.Lock()
        self._flights: dict[str, _Flight] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def keys(self) -> list[str]:
        """The cached keys, least recently used first."""
        with self._lock:
            return list(self._entries)

    def __contains__(self, key: str) -> bool:
        return key in self._entries

    @property
    def total_bytes(self) -> int:
        return self._total

    def get(self, key: str) -> V | None:
        """The cached value (now the most recently used), or None."""
        with self._lock:
            item = self._entries.get(key)
            if item is None:
                return None
            self._entries.move_to_end(key)
            return item[0]

    def put(self, key: str, value: V) -> V:
        """Cache ``value`` unless ``key`` is cached already; the cached value either way."""
        with self._lock:
            if key in self._entries:
                self._entries.move_to_end(key)
                return self._entries[key][0]
        nbytes = self._size_of(value)  # outside the lock: it may be slow or raise
        with self._lock:
            if key in self._entries:
                return self._entries[key][0]
            self._entries[key] = (value, nbytes)
            self._total += nbytes
            while self._total > self.max_bytes and len(self._entries) > 1:
                _, (_, dropped) = self._entries.popitem(last=False)
                self._total -= dropped
        self._changed()
        return value

    def get_or_build(self, key: str, build: Callable[[], V]) -> V:
        """The cached value, or ``build()``'s, cached; concurrent callers for one key build it once."""
        value = self.get(key)
        if value is not None:
            return value
        with self._lock:
            flight = self._flights.setdefault(key, _Flight())
            flight.waiters += 1
        try:
            with flight.lock:
                value = self.get(key)
                if value is None:
                    value = self.put(key, build())
                return value
        finally:
            with self._lock:
                flight.waiters -= 1
                if flight.waiters == 0:
                    del self._flights[key]

    def discard(self, key: str) -> None:
        """Forget ``key`` (no error if it is not cached)."""
        with self._lock:
            item = self._entries.pop(key, None)
            if item is not None:
                self._total -= item[1]
        if item is not None:
            self._changed()

    def _changed(self) -> None:
        if self._on_change is not None:
            self._on_change()
