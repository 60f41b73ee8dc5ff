"""``drmpc zenoh-config --tls --ros``: the ROS 2 side with mutual TLS and access rules (folder ``ros/``).

rmw_zenoh sessions are by default peers that find each other through a router (gossip) and then exchange
data directly, which no router rule could see. These configurations make every ROS 2 session (the agents'
and the ROS nodes') a Zenoh **client** of the router, scouting off, over mutual TLS with certificates of a
CA of its own (``ros/ca.pem``, separate from drmpc's mesh), so all ROS traffic passes the router, which
enforces (``access_control``, default deny, on ingress):

* agent ``X`` (common name ``X``) may publish only its own outputs (keys ``<domain>/X/{pose,plan,body,
  cmd_vel}/**``), ``/tf`` and ``/drmpc/markers`` (with the cache the latched publisher serves), subscribe only
  to its own inputs (``<domain>/X/{goal_pose,odom}/**``), and declare only the liveliness tokens of its own
  namespace ``/X`` (``@ros2_lv/<domain>/*/*/*/*/*/%X/**``: its node and endpoints), so it can neither
  publish nor announce another agent's topics;
* a ROS 2 node (common name ``ros``, the certificate the README's ``ZENOH_SESSION_CONFIG_URI`` file names)
  may publish only ``goal_pose`` and ``odom`` of any agent (``<domain>/*/goal_pose/**``,
  ``<domain>/*/odom/**``), subscribe to and query everything under ``<domain>/**``, and use the graph
  (tokens, liveliness subscriptions and queries under ``@ros2_lv/<domain>/**``); anything else it sends
  (``/rosout``, parameter services) is dropped at the router. So no ROS node can publish a robot's pose or
  plan, and no agent another's; a goal or odometry can come only from a holder of the ``ros`` certificate (the
  operator: one identity for every robot's goals and odometry; per-robot odometry identities are not made).

Known gaps: ``/tf`` and ``/drmpc/markers`` are shared keys, so an agent's certificate can publish a transform
or a marker naming another agent (the key cannot tell them apart); and a message the router refuses is
dropped without a trace countable by drmpc (Zenoh's ACL logs it at the router, nothing reaches the agents).

Files: ``ros/router.json5`` (for ``rmw_zenohd``: ``ZENOH_ROUTER_CONFIG_URI``), ``ros/<id>.json5`` (``drmpc agent
--ros --ros-zenoh``), ``ros/client.json5`` (``ZENOH_SESSION_CONFIG_URI`` of the ROS 2 nodes), with
``ros/<name>.pem|key`` and ``ros/ca.pem``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..exchange import MESSAGES
from .wire import ADMIN_SPACE as ADMIN

ROUTER, CLIENT = "ros-router", "ros"
#: what an agent publishes under its own namespace, and what it subscribes to there
OUTPUTS = ("pose", "plan", "body", "cmd_vel")
INPUTS = ("goal_pose", "odom")
GRAPH = ["liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def ros_acl(agent_ids: Sequence[str], domain: int = 0) -> dict[str, Any]:
    """The router's ``access_control`` section (see the module docstring)."""
    d = int(domain)
    rules: list[dict[str, Any]] = [
        {  # wildcards never match a chunk starting with @: the graph and the advanced publishers' keys by name
            "id": "send",
            "permission": "allow",
            "flows": ["egress"],
            "messages": list(MESSAGES),
            "key_exprs": ["**", f"{ADMIN}/{d}/**", "**/@adv/**"],
        },
        {
            "id": "graph",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": GRAPH,
            "key_exprs": [f"{ADMIN}/{d}/**"],
        },
        {
            "id": "ros-inputs",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put"],
            "key_exprs": [f"{d}/*/{t}/**" for t in INPUTS],
        },
        {
            "id": "ros-read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": GRAPH + ["declare_subscriber", "query"],  # liveliness too: advanced subscribers' tokens
            "key_exprs": [f"{d}/**", f"{d}/**/@adv/**"],
        },
        {
            "id": "fleet-shared",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put", "declare_queryable", "reply", "liveliness_token"],
            "key_exprs": [f"{d}/tf/**", f"{d}/drmpc/markers/**", f"{d}/drmpc/markers/**/@adv/**"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": CLIENT, "cert_common_names": [CLIENT]}]
    policies: list[dict[str, Any]] = [
        {"id": CLIENT, "rules": ["graph", "ros-inputs", "ros-read"], "subjects": [CLIENT]}
    ]
    for a in agent_ids:
        rules += [
            {
                "id": f"{a}-outputs",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put"],
                "key_exprs": [f"{d}/{a}/{t}/**" for t in OUTPUTS],
            },
            {
                "id": f"{a}-inputs",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["declare_subscriber"],
                "key_exprs": [f"{d}/{a}/{t}/**" for t in INPUTS],
            },
            {  # its node's and endpoints' tokens: namespace /<a> (mangled %<a>) is the 8th chunk
                "id": f"{a}-graph",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["liveliness_token"],
                "key_exprs": [f"{ADMIN}/{d}/*/*/*/*/*/%{a}/**"],
            },
        ]
        subjects.append({"id": a, "cert_common_names": [a]})
        own = ["fleet-shared", f"{a}-outputs", f"{a}-inputs", f"{a}-graph"]
        policies.append({"id": a, "rules": own, "subjects": [a]})
    policies.append({"id": ROUTER, "rules": ["send"], "subjects": [s["id"] for s in subjects]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def write_ros_configs(
    agent_ids: Sequence[str],
    out: str | os.PathLike[str],
    *,
    domain: int = 0,
    host: str = "127.0.0.1",
    port: int = 7447,
) -> dict[str, Path]:
    """Write the ``ros/`` folder (see the module docstring) into ``out``; the router listens on ``host:port``."""
    from ..exchange import make_pki, tls_transport

    d = Path(out).resolve()  # the files name the certificates by absolute path
    d.mkdir(parents=True, exist_ok=True)
    names = [ROUTER, CLIENT, *agent_ids]
    files = make_pki(d, {n: host for n in names})
    h = f"[{host}]" if ":" in host else host
    router_ep = f"tls/{h}:{int(port)}"
    scouting = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    paths: dict[str, Path] = {}

    def write(name: str, cfg: dict[str, Any], what: str) -> None:
        p = d / f"{'router' if name == ROUTER else 'client' if name == CLIENT else name}.json5"
        p.write_text(f"// drmpc zenoh-config --ros: {what}\n" + json.dumps(cfg, indent=2) + "\n", encoding="utf-8")
        paths[name] = p

    write(
        ROUTER,
        {
            "mode": "router",
            "listen": {"endpoints": [router_ep]},
            "scouting": scouting,
            "timestamping": {"enabled": True},
            "transport": tls_transport(files, ROUTER),
            "access_control": ros_acl(agent_ids, domain),
        },
        f"the ROS 2 router (rmw_zenohd: ZENOH_ROUTER_CONFIG_URI), domain {domain}, {router_ep}",
    )
    for name in [CLIENT, *agent_ids]:
        what = "ROS 2 nodes (ZENOH_SESSION_CONFIG_URI)" if name == CLIENT else f"agent {name} (--ros-zenoh)"
        cfg = {
            "mode": "client",
            "connect": {"endpoints": [router_ep]},
            "scouting": scouting,
            "timestamping": {"enabled": True},
            "transport": tls_transport(files, name),
        }
        write(name, cfg, what)
    return paths


def tls_endpoint(endpoint: str) -> tuple[str, int]:
    """``(host, port)`` of a ``tls/HOST:PORT`` (or ``tls/[IPv6]:PORT``) endpoint; ``ValueError`` otherwise."""
    proto, _, rest = endpoint.partition("/")
    host, _, port = rest.rpartition(":")
    if proto != "tls" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"expected a tls/HOST:PORT endpoint, found {endpoint!r}")
    return host.strip("[]"), int(port)


class RunRouter:
    """The ROS 2 side of ``drmpc launch --ros`` under the run's mutual TLS (the default): this process is the
    ROS router (what ``rmw_zenohd`` is), listening on ``endpoint`` with the access rules of :func:`ros_acl`,
    and ``folder`` (the run folder's ``ros/``) holds this run's certificates and configurations
    (:func:`write_ros_configs`): ``<id>.json5`` for the agents (``--ros-zenoh``) and ``client.json5`` for the
    ROS 2 nodes of the operator (``ZENOH_SESSION_CONFIG_URI``: the only identity that may publish
    ``goal_pose`` and ``odom``). The CA's key is deleted as soon as the certificates are made (nothing more is
    signed), and :meth:`close` deletes every private key: after the run nobody holds a credential of it."""

    def __init__(
        self, agent_ids: Sequence[str], folder: str | os.PathLike[str], *, domain: int = 0, endpoint: str
    ) -> None:
        from ..errors import BusError
        from ..exchange import require_zenoh

        host, port = tls_endpoint(endpoint)
        self.folder = Path(folder).resolve()
        self.endpoint = endpoint
        self.paths = write_ros_configs(agent_ids, self.folder, domain=domain, host=host, port=port)
        (self.folder / "ca.key").unlink(missing_ok=True)
        z = require_zenoh()
        try:
            self.session = z.open(z.Config.from_file(str(self.paths[ROUTER])))
        except z.ZError as exc:
            self.close()
            why = f"--ros-router {endpoint}: the ROS 2 router of this run cannot listen there: {exc}"
            raise BusError(why) from None

    def config(self, name: str) -> Path:
        """The configuration file of agent ``name``, or of the operator's ROS 2 nodes (``"ros"``)."""
        return self.paths[name]

    def close(self) -> None:
        session = getattr(self, "session", None)
        if session is not None:
            session.close()
            self.session = None
        for key in self.folder.glob("*.key"):
            key.unlink(missing_ok=True)
