"""One agent as a ROS 2 node on rmw_zenoh (``drmpc agent|launch ... --ros``): :class:`RosBridge`.

The bridge opens its own Zenoh session the way rmw_zenoh's sessions are set up (a peer that connects to the
router ``--ros-router``, default ``tcp/127.0.0.1:7447``, listens on loopback, gossip scouting, timestamping
on; multicast scouting off), separate from drmpc's own bus (which may be TLS with access rules). It declares
a node ``/<id>/drmpc`` and, every step (:meth:`RosBridge.publish_step`), publishes in the frame ``map``:

* ``/<id>/pose``     ``geometry_msgs/PoseStamped``    the measured head point and heading used by the solve;
* ``/<id>/plan``     ``nav_msgs/Path``                the plan applied (N + 1 poses, stamped ``dt`` apart);
* ``/<id>/body``     ``geometry_msgs/PolygonStamped`` the body polygon at that state;
* ``/<id>/cmd_vel``  ``geometry_msgs/TwistStamped``   the input applied (``linear.x = v``, ``angular.z = omega``);
* ``/tf``            ``tf2_msgs/TFMessage``           ``map -> <id>/base_link`` (the axle centre);
* ``/drmpc/markers`` ``visualization_msgs/MarkerArray`` latched (transient local, depth 1): the body
  (namespace ``<id>/body``), the set announced for the next step (``<id>/announced``: the body at each stage
  of the assumed plan, grown by the announced margin s(k); drawn mitred, a slight superset at the corners)
  and the obstacles (``obstacles``);

and subscribes to ``/<id>/goal_pose`` (``PoseStamped``) and ``/<id>/odom`` (``nav_msgs/Odometry``).
Every sample has rmw_zenoh's attachment and a liveliness token announces every endpoint
(:mod:`drmpc.ros.wire`). Stamps are wall-clock time (ROS time without ``use_sim_time``).

Inputs are validated; a bad one is dropped and counted by reason (``dropped``), never applied: no or a
malformed attachment, CDR that is not the type, a frame other than ``map``, a non-finite number, a stamp more
than ``max_age`` old (``goal``: 5 s, ``odom``: 1 s; a zero stamp is stale) or more than 1 s in the future, a goal
whose terminal region fails condition 5 (:class:`~drmpc.ros.goal.GoalSteer`), an odometry state outside the
workspace. A goal is applied by sliding the agent's goal (:mod:`drmpc.ros.goal`); once odometry has come,
the newest valid one stamped after the last ``cmd_vel`` replaces the simulated plant's state as the measured
state (:meth:`RosBridge.measure`).
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

import numpy as np

from ..errors import BusError
from . import messages as m
from . import wire
from .goal import GoalSteer

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
MAX_AGE_S = {"goal": 5.0, "odom": 1.0}
FUTURE_S = 1.0
PALETTE = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74))


def ros_config(router: str = DEFAULT_ROUTER) -> Any:
    """A ``zenoh.Config`` like rmw_zenoh's default session: peer, router endpoint, loopback, timestamps."""
    from ..exchange import make_config

    cfg = make_config(None, listen=["tcp/127.0.0.1:0"], connect=[router])
    cfg.insert_json5("timestamping/enabled", "true")
    cfg.insert_json5("scouting/gossip/enabled", "true")
    return cfg


def mitre_directions(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V, D)``: a convex polygon's vertices counter-clockwise and, per vertex, the mitre direction
    ``(n_prev + n_next) / (1 + n_prev . n_next)`` of its two edge normals: ``V + r D`` is the polygon whose
    edges are the edges pushed out by ``r``, which contains the polygon grown by the disc of radius ``r``."""
    V = np.asarray(vertices, float)
    area = 0.5 * np.sum(V[:, 0] * np.roll(V[:, 1], -1) - np.roll(V[:, 0], -1) * V[:, 1])
    if area < 0:
        V = V[::-1]
    edges = np.roll(V, -1, axis=0) - V
    n = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1)[:, None]
    prev = np.roll(n, 1, axis=0)
    D = (prev + n) / (1.0 + np.sum(prev * n, axis=1))[:, None]
    return V, D


def grown_outline(vertices: np.ndarray, r: float) -> np.ndarray:
    """The mitred outline of a convex polygon grown by ``r`` (:func:`mitre_directions`): a superset of the
    polygon grown by the disc of radius ``r``, exact along the edges, at most ``r (1/cos(a/2) - 1)`` beyond it
    at a corner turning by ``a``."""
    V, D = mitre_directions(vertices)
    return V + max(float(r), 0.0) * D


def announced_outlines(V: np.ndarray, D: np.ndarray, states: np.ndarray, margins: np.ndarray) -> np.ndarray:
    """The mitred outlines ``(K, n, 2)`` of a body (``V, D`` in its own frame) at the states ``(K, 3)``, grown
    by ``margins (K,)``: the announced sets of a plan (rotation and translation commute with the growth)."""
    local = V[None, :, :] + np.maximum(np.asarray(margins, float), 0.0)[:, None, None] * D[None, :, :]
    c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
    R = np.stack([np.stack([c, -s], axis=1), np.stack([s, c], axis=1)], axis=1)  # (K, 2, 2)
    return np.einsum("kij,knj->kni", R, local) + states[:, None, :2]


class _Pub:
    """One ROS publisher: its Zenoh publisher, liveliness token, GID and sequence number."""

    def __init__(self, bridge: RosBridge, topic: str, msgtype: str, qos: wire.Qos) -> None:
        z, s = bridge.zenoh, bridge.session
        h = m.type_hash(msgtype)
        self.key = wire.data_key(bridge.domain, topic, msgtype, h)
        self.token_key = wire.entity_token(
            wire.PUBLISHER, bridge.domain, bridge.zid, 0, bridge.next_id(), bridge.namespace, bridge.node,
            topic, msgtype, h, qos,
        )  # fmt: skip
        self.gid = wire.entity_gid(self.token_key)
        self.seq = 0
        if qos.latched:
            self.pub = z.ext.declare_advanced_publisher(
                s,
                self.key,
                reliability=z.Reliability.RELIABLE,
                congestion_control=z.CongestionControl.DROP,
                cache=z.ext.CacheConfig(qos.depth),
                publisher_detection=True,
                sample_miss_detection=z.ext.MissDetectionConfig(sporadic_heartbeat=0.5),
            )
        else:
            self.pub = s.declare_publisher(
                self.key, reliability=z.Reliability.RELIABLE, congestion_control=z.CongestionControl.DROP
            )
        self.token = s.liveliness().declare_token(self.token_key)

    def put(self, msg: Any, now_ns: int) -> None:
        self.seq += 1
        self.pub.put(m.encode(msg), attachment=wire.encode_attachment(self.seq, now_ns, self.gid))


class RosBridge:
    """The ROS 2 side of one agent. Build, :meth:`bind` to its :class:`~drmpc.run.AgentNode`, then the node
    calls :meth:`measure`, :meth:`steer` and :meth:`publish_step` every step and :meth:`close` at the end."""

    def __init__(
        self, agent_id: str, *, domain: int = 0, router: str = DEFAULT_ROUTER, config: str | None = None
    ) -> None:
        from ..exchange import require_zenoh

        if not 0 <= int(domain) <= 232:
            raise BusError(f"--ros-domain: a ROS domain id is 0..232, not {domain}")
        m.typestore()  # the ros extra, before anything opens
        self.zenoh = require_zenoh()
        self.id = agent_id
        self.domain = int(domain)
        self.namespace, self.node = f"/{agent_id}", "drmpc"
        try:
            if config is None:
                cfg = ros_config(router)
            else:  # e.g. ros/<id>.json5 of drmpc zenoh-config --tls --ros: the file decides
                from ..exchange import make_config

                cfg = make_config(config)
                cfg.insert_json5("timestamping/enabled", "true")
                eps = json.loads(cfg.get_json("connect/endpoints")) or []
                eps = [e for v in eps.values() for e in v] if isinstance(eps, dict) else eps
                router = ",".join(eps) or "(none configured)"
            self.session = self.zenoh.open(cfg)
        except self.zenoh.ZError as exc:
            raise BusError(f"the ROS 2 Zenoh session ({config or router}) cannot open: {exc}") from None
        self.zid = str(self.session.info.zid())
        self.router = router
        #: a router was reached when the session opened (else Zenoh keeps trying; ROS sees nothing until then)
        self.connected = bool(list(self.session.info.routers_zid()))
        self._ids = 0
        self._lock = threading.Condition()
        self._goal: np.ndarray | None = None
        self._odom: tuple[np.ndarray, int] | None = None
        self._pending: list[tuple[str, str, str]] = []
        self.received = {"goal": 0, "odom": 0}
        self.dropped: dict[str, int] = {}
        self.publish_ms: list[float] = []
        self.odom_used = 0
        self.odom_late = 0
        self._cmd_ns = 0  # stamp of the last cmd_vel: odometry older than it does not show that input's motion
        self.node_token = self.session.liveliness().declare_token(
            wire.node_token(self.domain, self.zid, 0, self.namespace, self.node)
        )
        self.pubs: dict[str, _Pub] = {}
        self._subs: list[Any] = []
        self._closed = False
        self.agent: Any = None
        self.steer_: GoalSteer | None = None
        self.event: Any = lambda step, kind, detail, **kw: None

    def next_id(self) -> int:
        self._ids += 1
        return self._ids

    # ------------------------------------------------------------------------------------------ binding
    def bind(self, node: Any) -> None:
        """Attach to an :class:`~drmpc.run.AgentNode`: its agent, scenario and event log; declares the
        publishers and the two subscriptions."""
        self.agent, self.scenario, self.event = node.agent, node.scenario, node.event
        self.index = node.index
        self.steer_ = GoalSteer(node.agent)
        self.dt_ns = int(round(self.scenario.dt * 1e9))
        self.body = node.params[node.index].body
        self.color = PALETTE[node.index % len(PALETTE)]
        self._V, self._D = mitre_directions(self.body.vertices)
        self._obstacles: Any = None
        ns = self.namespace
        for name, topic, kind, qos in (
            ("pose", f"{ns}/pose", m.POSE, wire.STREAM),
            ("plan", f"{ns}/plan", m.PATH, wire.STREAM),
            ("body", f"{ns}/body", m.POLYGON, wire.STREAM),
            ("cmd_vel", f"{ns}/cmd_vel", m.TWIST, wire.STREAM),
            ("tf", "/tf", m.TF, wire.Qos(depth=100)),
            ("markers", "/drmpc/markers", m.MARKERS, wire.LATCHED),
        ):
            self.pubs[name] = _Pub(self, topic, kind, qos)
        self._subscribe("goal", f"{ns}/goal_pose", m.POSE)
        self._subscribe("odom", f"{ns}/odom", m.ODOMETRY)
        if not self.connected:
            node.log(
                f"{self.id}: no Zenoh router at {self.router} yet (is rmw_zenohd running there?): ROS 2 nodes see "
                "this agent once one is reachable"
            )

    def _subscribe(self, what: str, topic: str, msgtype: str) -> None:
        h = m.type_hash(msgtype)
        key = wire.data_key(self.domain, topic, msgtype, h)
        tok = wire.entity_token(
            wire.SUBSCRIPTION, self.domain, self.zid, 0, self.next_id(), self.namespace, self.node, topic, msgtype,
            h, wire.STREAM,
        )  # fmt: skip

        def handler(sample: Any) -> None:
            try:
                self._on_sample(what, msgtype, sample)
            except Exception as exc:  # pragma: no cover - never take down Zenoh's thread
                self._drop(what, "internal", str(exc))

        self._subs.append(self.session.declare_subscriber(key, handler))
        self._subs.append(self.session.liveliness().declare_token(tok))

    # ------------------------------------------------------------------------------------------ inputs
    def _drop(self, what: str, reason: str, detail: str) -> None:
        """Count a dropped input; the event (kept for the log by the node's thread, :meth:`steer`) says why."""
        with self._lock:
            key = f"{what}:{reason}"
            self.dropped[key] = self.dropped.get(key, 0) + 1
            self._pending.append((f"ros_{what}_dropped", f"{reason}: {detail}", reason))

    def _on_sample(self, what: str, msgtype: str, sample: Any) -> None:
        with self._lock:
            self.received[what] += 1
        if sample.attachment is None:
            return self._drop(what, "no_attachment", "rmw_zenoh samples carry a 33-byte attachment")
        try:
            wire.decode_attachment(sample.attachment.to_bytes())
            msg = m.decode(sample.payload.to_bytes(), msgtype)
        except ValueError as exc:
            return self._drop(what, "malformed", str(exc))
        if what == "goal":
            value, frame, ns = m.goal_from_pose(msg)
            q = msg.pose.orientation
            finite = np.all(np.isfinite(value)) and all(math.isfinite(v) for v in (q.x, q.y, q.z, q.w))
        else:
            value, frame, ns = m.state_from_odometry(msg, float(self.agent.p.ell))
            finite = bool(np.all(np.isfinite(value)))
        if frame != m.FRAME:
            return self._drop(what, "frame", f"frame_id {frame!r}, expected {m.FRAME!r}")
        if not finite:
            return self._drop(what, "not_finite", "a NaN or infinite number")
        age = (time.time_ns() - ns) / 1e9
        if age > MAX_AGE_S[what]:
            return self._drop(what, "stale", f"stamp {age:.3g} s old (at most {MAX_AGE_S[what]:g} s)")
        if age < -FUTURE_S:
            return self._drop(what, "future", f"stamp {-age:.3g} s in the future")
        if what == "odom":
            x0, x1, y0, y1 = self.scenario.workspace
            if not (x0 <= value[0] <= x1 and y0 <= value[1] <= y1):
                return self._drop(what, "outside_workspace", f"head point {value[:2].tolist()}")
        with self._lock:
            if what == "goal":
                self._goal = value
            elif self._odom is None or ns >= self._odom[1]:
                self._odom = (value, ns)
                self._lock.notify_all()

    def measure(self, t: int, x: np.ndarray) -> np.ndarray:
        """The measured state of step t (once odometry has come): the newest valid odometry stamped after the
        last ``cmd_vel`` (so it shows the motion that input caused), waited for up to ``network.deadline``;
        without one, ``x`` (the simulated plant's prediction) and an ``odom_late`` event."""
        deadline = time.time() + float(self.scenario.network.deadline)
        with self._lock:
            if self._odom is None:
                return x
            while self._odom[1] < self._cmd_ns and time.time() < deadline:
                self._lock.wait(max(deadline - time.time(), 0.0))
            odom = self._odom
        if odom[1] < self._cmd_ns or (time.time_ns() - odom[1]) / 1e9 > MAX_AGE_S["odom"]:
            self.odom_late += 1
            self.event(t, "odom_late", "no odometry stamped after the last cmd_vel: the plant's prediction is used")
            return x
        self.odom_used += 1
        return odom[0].copy()

    def steer(self, t: int, x: np.ndarray, plans: dict[str, Any]) -> None:
        """Before the solve: take a new goal (refused with a reason when it fails condition 5) and slide the
        agent's goal toward it as far as is verified safe (:class:`GoalSteer`)."""
        assert self.steer_ is not None, "bind() first"
        with self._lock:
            goal, self._goal = self._goal, None
            pending, self._pending = self._pending, []
        for kind, detail, reason in pending:
            self.event(t, kind, detail, reason=reason)
        if goal is not None:
            why = self.steer_.request(goal)
            if why is not None:
                self._drop("goal", "clearance", f"goal {goal.tolist()}: {why}")
            else:
                self.event(t, "ros_goal", f"new goal {goal.tolist()} from /{self.id}/goal_pose")
        out = self.steer_.step(x, plans)
        if out is not None and out["kind"] != "goal_moved":
            self.event(t, out["kind"], f"goal now {np.asarray(out['goal']).tolist()}")

    # ------------------------------------------------------------------------------------------ outputs
    def publish_step(self, t: int, x: np.ndarray, u: np.ndarray, X: np.ndarray) -> None:
        """Publish step t: pose ``x``, plan ``X``, body, ``cmd_vel`` ``u``, tf and the markers."""
        if self._closed:
            return
        t0 = time.perf_counter()
        now = time.time_ns()
        x = np.asarray(x, float)
        p = self.pubs
        ell = float(self.agent.p.ell)
        p["pose"].put(m.pose_stamped(x[0], x[1], x[2], now), now)
        p["plan"].put(m.path(X, now, self.dt_ns), now)
        world = self.body.transform(x[:2], float(x[2])).vertices
        p["body"].put(m.polygon_stamped(world, now), now)
        p["cmd_vel"].put(m.twist_stamped(u[0], u[1], now, f"{self.id}/base_link"), now)
        self._cmd_ns = now
        axle = x[:2] - ell * np.array([math.cos(x[2]), math.sin(x[2])])
        p["tf"].put(m.tf_message(axle[0], axle[1], x[2], now, f"{self.id}/base_link"), now)
        plan = self.agent.assumed_plan(t + 1)
        announced = announced_outlines(self._V, self._D, plan.states, np.broadcast_to(plan.margins, len(plan.states)))
        if self._obstacles is None:  # static: built once
            loops = [o.polytope.vertices for o in self.scenario.obstacles]
            self._obstacles = m.line_marker("obstacles", 0, loops, now, (0.3, 0.3, 0.3, 1.0))
        markers = [
            m.line_marker(f"{self.id}/body", 0, [world], now, (*self.color, 1.0)),
            m.line_marker(f"{self.id}/announced", 0, list(announced), now, (*self.color, 0.35)),
            self._obstacles,
        ]
        p["markers"].put(m.marker_array(markers), now)
        self.publish_ms.append((time.perf_counter() - t0) * 1e3)

    def stats(self) -> dict[str, Any]:
        ms = np.asarray(self.publish_ms, float)
        return {
            "received": dict(self.received),
            "dropped": dict(self.dropped),
            "router_reached_at_start": self.connected,
            "odom_used": self.odom_used,
            "odom_late": self.odom_late,
            "publish_ms_median": float(np.median(ms)) if ms.size else None,
            "goal": np.asarray(self.agent.p.goal, float).tolist() if self.agent is not None else None,
        }

    def summary(self) -> str:
        return json.dumps(self.stats(), sort_keys=True)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.session.close()
        except Exception:  # pragma: no cover
            pass
