"""An in-process :class:`~drmpc.exchange.PlanBus`: every endpoint of a :class:`MemoryHub` sees the others'
messages at once, in order. For tests of the runtime (agents in threads) and single-process use.

Delivery is synchronous (the publisher's thread runs the subscribers' callbacks, which only queue), and a
``tap`` on the hub can drop, rewrite or record messages in flight (fault injection).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from .bus import match


class MemoryHub:
    """The shared medium. ``tap(sender_name, topic, payload) -> payload | None`` sees every message first."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: list[tuple[MemoryBus, str, Callable[[str, bytes], None]]] = []
        self._alive: dict[str, int] = {}
        self._watchers: list[Callable[[str, bool], None]] = []
        self._servers: list[tuple[str, Callable[[str], bytes | None]]] = []
        self.tap: Callable[[str, str, bytes], bytes | None] | None = None

    def connect(self, name: str = "") -> MemoryBus:
        return MemoryBus(self, name)

    # called by the endpoints
    def _publish(self, sender: str, topic: str, payload: bytes) -> None:
        if self.tap is not None:
            out = self.tap(sender, topic, payload)
            if out is None:
                return
            payload = out
        with self._lock:
            targets = [cb for _, pat, cb in self._subs if match(pat, topic)]
        for cb in targets:
            cb(topic, bytes(payload))

    def _set_alive(self, name: str, alive: bool) -> None:
        with self._lock:
            n = self._alive.get(name, 0) + (1 if alive else -1)
            changed = (n > 0) != (self._alive.get(name, 0) > 0)
            self._alive[name] = max(n, 0)
            watchers = list(self._watchers)
        if changed:
            for w in watchers:
                w(name, alive)

    def _watch(self, cb: Callable[[str, bool], None]) -> None:
        with self._lock:
            self._watchers.append(cb)
            now = [k for k, v in self._alive.items() if v > 0]
        for k in now:
            cb(k, True)

    def _request(self, topic: str) -> bytes | None:
        with self._lock:
            handlers = [h for pat, h in self._servers if match(pat, topic)]
        for h in handlers:
            out = h(topic)
            if out is not None:
                return out
        return None


class MemoryBus:
    """One endpoint of a :class:`MemoryHub`."""

    def __init__(self, hub: MemoryHub, name: str = "") -> None:
        self.hub = hub
        self.name = name
        self._alive: list[str] = []
        self._closed = False

    def publish(self, topic: str, payload: bytes) -> None:
        if not self._closed:
            self.hub._publish(self.name, topic, payload)

    def subscribe(self, pattern: str, callback: Callable[[str, bytes], None]) -> None:
        with self.hub._lock:
            self.hub._subs.append((self, pattern, callback))

    def declare_alive(self, name: str) -> None:
        self._alive.append(name)
        self.hub._set_alive(name, True)

    def watch_alive(self, callback: Callable[[str, bool], None]) -> None:
        self.hub._watch(callback)

    def serve(self, pattern: str, handler: Callable[[str], bytes | None]) -> None:
        with self.hub._lock:
            self.hub._servers.append((pattern, handler))

    def request(self, topic: str, timeout: float) -> bytes | None:
        return self.hub._request(topic)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with self.hub._lock:
            self.hub._subs = [s for s in self.hub._subs if s[0] is not self]
        for name in self._alive:
            self.hub._set_alive(name, False)
        self._alive = []
