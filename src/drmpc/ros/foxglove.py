"""``drmpc run|launch --foxglove``: a live view in Foxglove (``foxglove-sdk``, the ``foxglove`` extra) of the
channels the ``--ros`` interface publishes, with the MCAP as a by-product.

:class:`LiveView` serves a Foxglove WebSocket server (loopback ``127.0.0.1:8765`` unless told otherwise: open
``ws://127.0.0.1:8765`` in Foxglove) and, every step, logs in the frame ``map``, stamped with the run's clock
(step t at t * dt from 0, as the MCAP export):

* ``/<id>/pose`` (PoseStamped, the head point), ``/<id>/plan`` (Path, the plan applied), ``/<id>/body``
  (PolygonStamped), ``/<id>/cmd_vel`` (TwistStamped, the input applied), ``/tf`` (``map -> <id>/base_link``,
  the axle centre), ``/drmpc/markers`` (MarkerArray: bodies, the applied plan's stages grown by the announced
  margins s(k), obstacles);

as ROS 2 messages (``ros2msg`` schemas and CDR from rosbags, rosbag2's channel metadata). With ``mcap`` the
same channels go to that file as they are logged (Foxglove's MCAP sink): the file a ROS 2 tool can open.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import MissingExtra
from . import messages as m
from .bridge import PALETTE, announced_outlines, mitre_directions

#: rosbag2's ``offered_qos_profiles`` (Jazzy's YAML) of a reliable, volatile, keep-last-10 publisher
OFFERED_QOS = (
    "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"
    "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false"
)


def require_foxglove() -> Any:
    try:
        import foxglove
    except ImportError:
        raise MissingExtra("foxglove", "foxglove-sdk", "the live view (--foxglove)") from None
    return foxglove


class LiveView:
    """The fleet's channels on a Foxglove server (and an MCAP file). Call :meth:`step` with each step's
    results (the ``progress`` callback of :func:`drmpc.run.run`) or :meth:`record` with each agent's record
    (``drmpc launch``), then :meth:`close`."""

    def __init__(
        self,
        scenario: Any,
        params: list[Any],
        *,
        host: str = "127.0.0.1",
        port: int = 8765,
        mcap: str | None = None,
    ) -> None:
        fox = require_foxglove()
        m.typestore()
        self.fox, self.sc, self.params = fox, scenario, params
        self.ids = list(scenario.agent_ids)
        self.dt_ns = int(round(scenario.dt * 1e9))
        self.ctx = fox.Context()
        self.server = fox.start_server(name="drmpc", host=host, port=int(port), context=self.ctx)
        self.port = self.server.port
        self.mcap = fox.open_mcap(str(mcap), allow_overwrite=True, context=self.ctx) if mcap else None
        self.channels: dict[str, Any] = {}
        self.outlines = [mitre_directions(p.body.vertices) for p in params]
        self.logged = 0
        self.failed = 0  # records :meth:`record` could not log (it never raises into the recorder)
        self.first_failure: str | None = None
        self._obstacles = None

    def _log(self, topic: str, msg: Any, ns: int) -> None:
        ch = self.channels.get(topic)
        if ch is None:
            kind = msg.__msgtype__
            schema = self.fox.Schema(name=kind, encoding="ros2msg", data=m.msgdef(kind).encode())
            meta = {"offered_qos_profiles": OFFERED_QOS, "topic_type_hash": m.type_hash(kind)}
            ch = self.fox.Channel(topic, schema=schema, message_encoding="cdr", context=self.ctx, metadata=meta)
            self.channels[topic] = ch
        ch.log(m.encode(msg), log_time=int(ns))
        self.logged += 1

    def _agent(self, i: int, X: np.ndarray, u: np.ndarray, ns: int) -> list[Any]:
        """Log agent i's pose, plan, body, cmd_vel and tf of one step; returns its two markers."""
        aid, p = self.ids[i], self.params[i]
        X = np.asarray(X, float)
        x, u = X[0], np.asarray(u, float)
        self._log(f"/{aid}/pose", m.pose_stamped(x[0], x[1], x[2], ns), ns)
        self._log(f"/{aid}/plan", m.path(X, ns, self.dt_ns), ns)
        world = p.body.transform(x[:2], float(x[2])).vertices
        self._log(f"/{aid}/body", m.polygon_stamped(world, ns), ns)
        self._log(f"/{aid}/cmd_vel", m.twist_stamped(u[0], u[1], ns, f"{aid}/base_link"), ns)
        axle = x[:2] - p.ell * np.array([math.cos(x[2]), math.sin(x[2])])
        self._log("/tf", m.tf_message(axle[0], axle[1], x[2], ns, f"{aid}/base_link"), ns)
        V, D = self.outlines[i]
        sets = announced_outlines(V, D, X, np.asarray(p.s, float))
        color = PALETTE[i % len(PALETTE)]
        return [
            m.line_marker(f"{aid}/body", 0, [world], ns, (*color, 1.0)),
            m.line_marker(f"{aid}/announced", 0, list(sets), ns, (*color, 0.35)),
        ]

    def _obstacle_marker(self, ns: int) -> Any:
        if self._obstacles is None:
            loops = [o.polytope.vertices for o in self.sc.obstacles]
            self._obstacles = m.line_marker("obstacles", 0, loops, ns, (0.3, 0.3, 0.3, 1.0))
        return self._obstacles

    def step(self, t: int, steps: int, results: list[Any]) -> None:
        """Log step t from the agents' results (``AgentStep``: the plan ``X`` starts at the measured state),
        with one ``/drmpc/markers`` array for the fleet."""
        ns = int(t) * self.dt_ns
        markers = []
        for i, r in enumerate(results):
            markers += self._agent(i, r.X, r.u, ns)
        markers.append(self._obstacle_marker(ns))
        self._log("/drmpc/markers", m.marker_array(markers), ns)

    def record(self, agent_id: str, t: int, tree: dict[str, Any]) -> None:
        """Log one agent's record of step t as it arrives (``drmpc launch --foxglove``: the recorder's
        ``on_record``; ``tree`` holds the plan ``X`` and the input ``u``). Its markers (body, announced sets,
        obstacles) go out as one ``/drmpc/markers`` array per agent and step, as each agent's ``--ros`` bridge
        publishes them."""
        ns = int(t) * self.dt_ns
        try:
            markers = self._agent(self.ids.index(agent_id), tree["X"], tree["u"], ns)
            self._log("/drmpc/markers", m.marker_array([*markers, self._obstacle_marker(ns)]), ns)
        except Exception as exc:  # noqa: BLE001 - the view never stops the run: counted, the first one kept
            self.failed += 1
            self.first_failure = self.first_failure or f"{agent_id}@{t}: {type(exc).__name__}: {exc}"

    def chain(self, progress: Any) -> Any:
        """A ``progress`` callback for :func:`drmpc.run.run` (called with the number of steps done) that calls
        ``progress`` (may be None), then logs the step just done."""

        def both(done: int, steps: int, results: list[Any]) -> None:
            if progress is not None:
                progress(done, steps, results)
            self.step(done - 1, steps, results)

        return both

    def close(self) -> None:
        if self.mcap is not None:
            self.mcap.close()
            self.mcap = None
        self.server.stop()
