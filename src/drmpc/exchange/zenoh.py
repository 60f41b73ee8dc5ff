"""A :class:`~drmpc.exchange.PlanBus` over Zenoh (``pip install "drmpc[zenoh]"``): one process per robot.

Sessions are peers (no router needed). Without a configuration file a session listens on the loopback
endpoints it is given, connects to the ones it is given, and scouting by multicast is off, so nothing leaves
this machine unless configured (:func:`make_config`). With a file (JSON5, e.g. from ``drmpc zenoh-config``)
the file decides; ``listen``/``connect`` given here replace its endpoints.

Zenoh's own log is off unless ``RUST_LOG`` is set (``zenoh.try_init_log_from_env``): that is the only place where
messages refused by the access rules show up, at TRACE level (README, "Trust model"); Zenoh 1.10's drop counters
need a build with its ``stats`` feature, which the ``eclipse-zenoh`` wheel lacks.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

from ..errors import BusError, MissingExtra
from .bus import check_run_id

_LOG_READY = False


def require_zenoh() -> Any:
    """The ``zenoh`` module, or :class:`MissingExtra` naming the extra to install."""
    global _LOG_READY
    try:
        import zenoh
    except ImportError:
        raise MissingExtra("zenoh", "eclipse-zenoh", "the distributed runtime") from None
    if not _LOG_READY:
        _LOG_READY = True
        zenoh.try_init_log_from_env()  # nothing unless RUST_LOG is set
    return zenoh


def make_config(
    source: str | os.PathLike[str] | dict[str, Any] | None = None,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
) -> Any:
    """A ``zenoh.Config``: from a JSON5 file or a dict, else peer mode with multicast scouting off; the
    ``listen``/``connect`` endpoints, when given, replace the configured ones."""
    zenoh = require_zenoh()
    try:
        if source is None:
            cfg = zenoh.Config()
            cfg.insert_json5("mode", '"peer"')
            cfg.insert_json5("scouting/multicast/enabled", "false")
            if listen is None:
                listen = ["tcp/127.0.0.1:0"]
        elif isinstance(source, dict):
            cfg = zenoh.Config.from_json5(json.dumps(source))
        else:
            path = os.fspath(source)
            if not os.path.isfile(path):
                raise BusError(f"Zenoh configuration file not found: {path!r}")
            cfg = zenoh.Config.from_file(path)
        if listen is not None:
            cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if connect is not None:
            cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    except zenoh.ZError as exc:
        raise BusError(f"invalid Zenoh configuration {str(source or '')!r}: {exc}") from None
    return cfg


class ZenohBus:
    """Topics ``T`` live under the key ``drmpc/<run>/T``; liveliness tokens under ``drmpc/<run>/alive/<name>``."""

    def __init__(
        self,
        run_id: str,
        config: str | os.PathLike[str] | dict[str, Any] | None = None,
        *,
        listen: list[str] | None = None,
        connect: list[str] | None = None,
    ) -> None:
        self.zenoh = zenoh = require_zenoh()
        self.prefix = "drmpc/" + check_run_id(run_id)
        cfg = make_config(config, listen=listen, connect=connect)
        try:
            self.session = zenoh.open(cfg)
        except zenoh.ZError as exc:
            raise BusError(f"cannot open the Zenoh session: {exc}") from None
        self._pubs: dict[str, Any] = {}
        self._entities: list[Any] = []
        self._tokens: list[Any] = []
        self._closed = False

    def _key(self, topic: str) -> str:
        return f"{self.prefix}/{topic}"

    def _topic(self, key: str) -> str:
        return key[len(self.prefix) + 1 :] if key.startswith(self.prefix + "/") else key

    def publish(self, topic: str, payload: bytes) -> None:
        if self._closed:
            return
        pub = self._pubs.get(topic)
        if pub is None:
            z = self.zenoh
            pub = self.session.declare_publisher(
                self._key(topic),
                congestion_control=z.CongestionControl.BLOCK,
                reliability=z.Reliability.RELIABLE,
                express=True,
            )
            self._pubs[topic] = pub
        pub.put(payload)

    def subscribe(self, pattern: str, callback: Callable[[str, bytes], None]) -> None:
        def handler(sample: Any) -> None:
            try:
                callback(self._topic(str(sample.key_expr)), sample.payload.to_bytes())
            except Exception:  # pragma: no cover - a callback must never take down Zenoh's thread
                pass

        self._entities.append(self.session.declare_subscriber(self._key(pattern), handler))

    def declare_alive(self, name: str) -> None:
        self._tokens.append(self.session.liveliness().declare_token(self._key(f"alive/{name}")))

    def watch_alive(self, callback: Callable[[str, bool], None]) -> None:
        put = self.zenoh.SampleKind.PUT

        def handler(sample: Any) -> None:
            try:
                callback(str(sample.key_expr).rsplit("/", 1)[-1], sample.kind == put)
            except Exception:  # pragma: no cover
                pass

        sub = self.session.liveliness().declare_subscriber(self._key("alive/*"), handler, history=True)
        self._entities.append(sub)

    def serve(self, pattern: str, handler: Callable[[str], bytes | None]) -> None:
        def on_query(query: Any) -> None:
            try:
                out = handler(self._topic(str(query.key_expr)))
                if out is not None:
                    query.reply(query.key_expr, out)
            except Exception:  # pragma: no cover
                pass

        self._entities.append(self.session.declare_queryable(self._key(pattern), on_query))

    def request(self, topic: str, timeout: float) -> bytes | None:
        try:
            replies = self.session.get(self._key(topic), timeout=float(timeout))
            for reply in replies:
                if reply.ok is not None:
                    return bytes(reply.ok.payload.to_bytes())
        except self.zenoh.ZError:  # pragma: no cover
            return None
        return None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for tok in self._tokens:
            try:
                tok.undeclare()
            except Exception:  # pragma: no cover
                pass
        try:
            self.session.close()
        except Exception:  # pragma: no cover
            pass
