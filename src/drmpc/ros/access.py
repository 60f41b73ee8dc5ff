"""``drmpc zenoh-config --tls --ros``: the ROS 2 side with mutual TLS and access rules (folder ``ros/``).

rmw_zenoh sessions are by default peers that find each other through a router (gossip) and then exchange
data directly, which no router rule could see. These configurations make every ROS 2 session (the agents'
and the ROS nodes') a Zenoh **client** of the router, scouting off, over mutual TLS with certificates of a
CA of its own (``ros/ca.pem``, separate from drmpc's mesh), so all ROS traffic passes the router, which
enforces (``access_control``, default deny, on ingress):

* agent ``X`` (common name ``X``) may publish only its own topics (keys ``<domain>/X/**``: pose, plan, body,
  cmd_vel), ``/tf`` and ``/drmpc/markers`` (with the cache the latched publisher serves), subscribe only to
  ``<domain>/X/**`` (its goal_pose and odom), and declare liveliness tokens under ``@ros2_lv/<domain>/**``;
* a ROS 2 node (common name ``ros``, the certificate the README's ``ZENOH_SESSION_CONFIG_URI`` file names)
  may publish only ``goal_pose`` and ``odom`` of any agent (``<domain>/*/goal_pose/**``,
  ``<domain>/*/odom/**``), subscribe to and query everything under ``<domain>/**``, and use the graph
  (tokens, liveliness subscriptions and queries under ``@ros2_lv/<domain>/**``); anything else it sends
  (``/rosout``, parameter services) is dropped at the router. So no ROS node can publish a robot's pose or
  plan, and no agent another's; a goal or odometry can come from any holder of the ``ros`` certificate.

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

ROUTER, CLIENT = "ros-router", "ros"
EGRESS = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
GRAPH = ["liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def ros_acl(agent_ids: Sequence[str], domain: int = 0) -> dict[str, Any]:
    """The router's ``access_control`` section (see the module docstring)."""
    d = int(domain)
    rules: list[dict[str, Any]] = [
        {"id": "send", "permission": "allow", "flows": ["egress"], "messages": list(EGRESS), "key_exprs": ["**"]},
        {
            "id": "graph",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": GRAPH,
            "key_exprs": [f"@ros2_lv/{d}/**"],
        },
        {
            "id": "ros-inputs",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put"],
            "key_exprs": [f"{d}/*/goal_pose/**", f"{d}/*/odom/**"],
        },
        {
            "id": "ros-read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": GRAPH + ["declare_subscriber", "query"],  # liveliness too: advanced subscribers' tokens
            "key_exprs": [f"{d}/**"],
        },
        {
            "id": "fleet-shared",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put", "declare_queryable", "reply", "liveliness_token"],
            "key_exprs": [f"{d}/tf/**", f"{d}/drmpc/markers/**"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": CLIENT, "cert_common_names": [CLIENT]}]
    policies: list[dict[str, Any]] = [
        {"id": CLIENT, "rules": ["graph", "ros-inputs", "ros-read"], "subjects": [CLIENT]}
    ]
    for a in agent_ids:
        rules.append(
            {
                "id": f"{a}-own",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put", "declare_subscriber"],
                "key_exprs": [f"{d}/{a}/**"],
            }
        )
        subjects.append({"id": a, "cert_common_names": [a]})
        policies.append({"id": a, "rules": ["graph", "fleet-shared", f"{a}-own"], "subjects": [a]})
    policies.append({"id": ROUTER, "rules": ["send"], "subjects": [s["id"] for s in subjects]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def _tls(files: dict[str, dict[str, Path]], name: str) -> dict[str, Any]:
    f = files[name]
    return {
        "link": {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": str(files["ca"]["cert"]),
                "listen_private_key": str(f["key"]),
                "listen_certificate": str(f["cert"]),
                "connect_private_key": str(f["key"]),
                "connect_certificate": str(f["cert"]),
                "enable_mtls": True,
                "verify_name_on_connect": True,
            },
        }
    }


def write_ros_configs(
    agent_ids: Sequence[str],
    out: str | os.PathLike[str],
    *,
    domain: int = 0,
    host: str = "127.0.0.1",
    port: int = 7447,
) -> dict[str, Path]:
    """Write the ``ros/`` folder (see the module docstring) into ``out``; the router listens on ``host:port``."""
    from ..exchange import make_pki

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
            "transport": _tls(files, ROUTER),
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
            "transport": _tls(files, name),
        }
        write(name, cfg, what)
    return paths
