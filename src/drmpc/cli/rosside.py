"""The ROS 2 side of the runtime's command line (``drmpc agent|launch --ros``, folder ``cli/``): the ``--ros``
flags checked before anything starts, an agent's :class:`~drmpc.ros.RosBridge`, and how ``drmpc launch --ros``
sets up the ROS side (:func:`launch_ros`: under the run's mutual TLS this process is the ROS router).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import UsageError


def ros_flags(args: argparse.Namespace) -> list[str]:
    """``--ros [--ros-domain D] [--ros-router ENDPOINT]`` checked before anything starts, as agent arguments."""
    import re

    domain, router = args.ros_domain, args.ros_router
    if not args.ros:
        if domain is not None or router is not None or getattr(args, "ros_zenoh", None) is not None:
            raise UsageError("--ros-domain/--ros-router/--ros-zenoh: add --ros (they configure the ROS 2 interface)")
        return []
    if domain is not None and not 0 <= domain <= 232:
        raise UsageError(f"--ros-domain: a ROS domain id (ROS_DOMAIN_ID) is 0..232, found {domain}")
    if router is not None and not re.fullmatch(r"(tcp|udp|tls|quic|ws|unixsock-stream)/\S+", router):
        raise UsageError(f"--ros-router: expected a Zenoh endpoint such as tcp/127.0.0.1:7447, found {router!r}")
    out = ["--ros"]
    if domain is not None:
        out += ["--ros-domain", str(domain)]
    if router is not None:
        out += ["--ros-router", router]
    return out


def ros_bridge(args: argparse.Namespace) -> Any:
    """The agent's :class:`~drmpc.ros.RosBridge` when ``--ros`` is given, else None."""
    if not ros_flags(args):
        return None
    from ..ros import DEFAULT_ROUTER, RosBridge

    config = getattr(args, "ros_zenoh", None)
    if config is not None and not Path(config).is_file():
        raise UsageError(f"--ros-zenoh: {config} not found (drmpc zenoh-config --tls --ros writes ros/<id>.json5)")
    return RosBridge(args.id, domain=args.ros_domain or 0, router=args.ros_router or DEFAULT_ROUTER, config=config)


def launch_ros(args: argparse.Namespace, sc: Any, out: Path, extra: dict[str, list[str]]) -> Any:
    """The ROS 2 side of ``drmpc launch --ros``: adds each agent's ``--ros ...`` arguments to ``extra``; returns
    the :class:`~drmpc.ros.RunRouter` when this process is the ROS router (see below), else None.

    * the default (the run's mutual TLS): this run's ROS certificates and access rules in ``<out>/ros``, and
      this process the ROS router on ``--ros-router`` (a ``tls/`` endpoint, default ``tls/127.0.0.1:7447``);
      ROS 2 nodes connect with ``<out>/ros/client.json5`` (the operator: goals and odometry);
    * ``--zenoh-dir DIR`` with ``DIR/ros`` (``zenoh-config --tls --ros``): its ``ros/<id>.json5``, the router
      being the user's ``rmw_zenohd`` with ``DIR/ros/router.json5``;
    * ``--insecure`` (or a ``--zenoh-dir`` without ``ros/``): plain TCP to the user's router ``--ros-router``.
    """
    flags = ros_flags(args)
    if not flags:
        return None
    domain = ["--ros-domain", str(args.ros_domain)] if args.ros_domain is not None else []
    folder = Path(args.zenoh_dir) / "ros" if args.zenoh_dir else None
    if folder is not None and folder.is_dir():
        if args.ros_router is not None:
            raise UsageError(f"--ros-router: with --zenoh-dir the files in {folder} name the router; drop the flag")
        for aid in sc.agent_ids:
            cfg = folder / f"{aid}.json5"
            if not cfg.is_file():
                raise UsageError(f"--zenoh-dir: {cfg} is missing; write the folder with drmpc zenoh-config --tls --ros")
            extra.setdefault(aid, []).extend(["--ros", *domain, "--ros-zenoh", str(cfg)])
        print(f"  ROS 2 side: mutual TLS and access rules of {folder} (the router: rmw_zenohd with router.json5)")
        return None
    if args.insecure or folder is not None:
        for aid in sc.agent_ids:
            extra.setdefault(aid, []).extend(flags)
        print(f"  ROS 2 side: plain TCP to the router {args.ros_router or 'tcp/127.0.0.1:7447'} (no certificates)")
        return None
    from ..ros import RunRouter, tls_endpoint

    endpoint = args.ros_router or "tls/127.0.0.1:7447"
    try:
        tls_endpoint(endpoint)
    except ValueError as exc:
        raise UsageError(
            f"--ros-router: {exc}: under the run's TLS this process is the ROS router (add --insecure for a plain "
            "ROS side through your own rmw_zenohd)"
        ) from None
    router = RunRouter(sc.agent_ids, out / "ros", domain=args.ros_domain or 0, endpoint=endpoint)
    for aid in sc.agent_ids:
        extra.setdefault(aid, []).extend(["--ros", *domain, "--ros-zenoh", str(router.config(aid))])
    print(
        f"  ROS 2 side: router on {endpoint}, mutual TLS and access rules of this run; ROS 2 nodes: "
        f"ZENOH_SESSION_CONFIG_URI={router.config('ros')} (keys deleted at the end)"
    )
    return router
