"""ROS 2 without ROS: agents that nodes on rmw_zenoh can see and drive (the ``ros`` extra: ``rosbags``).

:mod:`~drmpc.ros.wire` is rmw_zenoh's wire format (keys, liveliness tokens, QoS chunk, attachment),
:mod:`~drmpc.ros.messages` the ROS 2 messages through rosbags (CDR, type hashes, definitions),
:mod:`~drmpc.ros.goal` how a goal from ROS is applied safely, :mod:`~drmpc.ros.bridge` the node one agent
runs (``drmpc agent|launch ... --ros``), :mod:`~drmpc.ros.access` the TLS and access rules of the ROS side
(``drmpc zenoh-config --tls --ros``), :mod:`~drmpc.ros.foxglove` the live view (``drmpc run --foxglove``).
README, "ROS 2".
"""

from . import messages, wire
from .access import RunRouter, ros_acl, tls_endpoint, write_ros_configs
from .bridge import (
    DEFAULT_ROUTER,
    MAX_AGE_S,
    RosBridge,
    announced_outlines,
    grown_outline,
    mitre_directions,
    ros_config,
)
from .foxglove import LiveView, require_foxglove
from .goal import FRACTIONS, GoalSteer

__all__ = [
    "DEFAULT_ROUTER",
    "FRACTIONS",
    "MAX_AGE_S",
    "GoalSteer",
    "LiveView",
    "RosBridge",
    "RunRouter",
    "announced_outlines",
    "grown_outline",
    "messages",
    "mitre_directions",
    "require_foxglove",
    "ros_acl",
    "ros_config",
    "tls_endpoint",
    "wire",
    "write_ros_configs",
]
