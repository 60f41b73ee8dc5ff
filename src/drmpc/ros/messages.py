"""ROS 2 messages through ``rosbags`` (the ``ros`` extra): CDR, REP-2016 type hashes, message definitions.

The type store is rosbags' Jazzy store (the message definitions Jazzy and Kilted ship; the hashes of the
types used here are the same in both). CDR is little-endian with the 4-byte encapsulation header
``00 01 00 00``, what rmw_zenoh puts on the wire. Nothing is fetched at run time.

Frames: everything is in ``map``. drmpc's state is the **head point** ``p = axle + ell (cos theta, sin theta)``
and the heading; a ``PoseStamped`` on ``/<id>/pose`` is the head point, while ``/tf`` ``map -> <id>/base_link``
and ``nav_msgs/Odometry`` are the axle centre (REP-105's ``base_link``): :func:`state_from_odometry` moves
the odometry's pose ``ell`` ahead along its heading.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np

from ..errors import MissingExtra

POSE = "geometry_msgs/msg/PoseStamped"
PATH = "nav_msgs/msg/Path"
POLYGON = "geometry_msgs/msg/PolygonStamped"
MARKERS = "visualization_msgs/msg/MarkerArray"
TWIST = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"
FRAME = "map"
CDR_HEADER = b"\x00\x01\x00\x00"


@cache
def typestore() -> Any:
    """rosbags' Jazzy type store, or :class:`MissingExtra` naming the ``ros`` extra."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise MissingExtra("ros", "rosbags", "the ROS 2 interface (--ros) and the MCAP export") from None
    return get_typestore(Stores.ROS2_JAZZY)


@cache
def type_hash(msgtype: str) -> str:
    """``RIHS01_<64 hex>`` of a message type (REP-2016), as rosidl computes it."""
    return str(typestore().hash_rihs01(msgtype))


@cache
def msgdef(msgtype: str) -> str:
    """The concatenated ``.msg`` definition (MCAP's ``ros2msg`` schema, as rosbag2 writes it)."""
    return str(typestore().generate_msgdef(msgtype, ros_version=2)[0])


def encode(msg: Any) -> bytes:
    """CDR little-endian bytes (with the encapsulation header) of a rosbags message object."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def decode(data: bytes, msgtype: str) -> Any:
    """A message object from CDR bytes; ``ValueError`` when they are not a ``msgtype``."""
    if bytes(data[:4]) != CDR_HEADER:
        raise ValueError(f"not little-endian CDR (header {bytes(data[:4]).hex()})")
    try:
        return typestore().deserialize_cdr(bytes(data), msgtype)
    except Exception as exc:  # rosbags raises several kinds on short or malformed buffers
        raise ValueError(f"not a {msgtype}: {exc}") from None


# ------------------------------------------------------------------------------------------------ builders


def _t(name: str) -> Any:
    return typestore().types[name]


def stamp(ns: int) -> Any:
    """``builtin_interfaces/Time`` of a time in ns."""
    return _t("builtin_interfaces/msg/Time")(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_ns(time_msg: Any) -> int:
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def header(ns: int, frame: str = FRAME) -> Any:
    return _t("std_msgs/msg/Header")(stamp=stamp(ns), frame_id=frame)


def _point(x: float, y: float) -> Any:
    return _t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0)


def _yaw(theta: float) -> Any:
    return _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def yaw_of(q: Any) -> float:
    """The heading of a quaternion (rotation about z; any roll/pitch is ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_stamped(x: float, y: float, theta: float, ns: int, frame: str = FRAME) -> Any:
    pose = _t("geometry_msgs/msg/Pose")(position=_point(x, y), orientation=_yaw(theta))
    return _t(POSE)(header=header(ns, frame), pose=pose)


def path(states: np.ndarray, ns: int, dt_ns: int) -> Any:
    """``nav_msgs/Path`` of states ``(K, 3)``, pose k stamped ``ns + k dt``."""
    poses = [pose_stamped(s[0], s[1], s[2], ns + k * dt_ns) for k, s in enumerate(np.asarray(states, float))]
    return _t(PATH)(header=header(ns), poses=poses)


def polygon_stamped(vertices: np.ndarray, ns: int) -> Any:
    P32 = _t("geometry_msgs/msg/Point32")
    pts = [P32(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(vertices, float)]
    return _t(POLYGON)(header=header(ns), polygon=_t("geometry_msgs/msg/Polygon")(points=pts))


def twist_stamped(v: float, omega: float, ns: int, frame: str) -> Any:
    V3 = _t("geometry_msgs/msg/Vector3")
    tw = _t("geometry_msgs/msg/Twist")(linear=V3(x=float(v), y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=float(omega)))
    return _t(TWIST)(header=header(ns, frame), twist=tw)


def tf_message(x: float, y: float, theta: float, ns: int, child: str) -> Any:
    V3 = _t("geometry_msgs/msg/Vector3")
    tr = _t("geometry_msgs/msg/Transform")(translation=V3(x=float(x), y=float(y), z=0.0), rotation=_yaw(theta))
    ts = _t("geometry_msgs/msg/TransformStamped")(header=header(ns), child_frame_id=child, transform=tr)
    return _t(TF)(transforms=[ts])


def odometry(x: float, y: float, theta: float, ns: int, child: str, frame: str = FRAME) -> Any:
    """``nav_msgs/Odometry`` of an axle pose (zero twist and covariances): what a robot base publishes."""
    T = _t
    pose = T("geometry_msgs/msg/PoseWithCovariance")(
        pose=T("geometry_msgs/msg/Pose")(position=_point(x, y), orientation=_yaw(theta)), covariance=np.zeros(36)
    )
    V3 = T("geometry_msgs/msg/Vector3")
    tw = T("geometry_msgs/msg/Twist")(linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0))
    twist = T("geometry_msgs/msg/TwistWithCovariance")(twist=tw, covariance=np.zeros(36))
    return T(ODOMETRY)(header=header(ns, frame), child_frame_id=child, pose=pose, twist=twist)


def _color(r: float, g: float, b: float, a: float = 1.0) -> Any:
    return _t("std_msgs/msg/ColorRGBA")(r=float(r), g=float(g), b=float(b), a=float(a))


def line_marker(ns_name: str, ident: int, loops: list[np.ndarray], ns: int, color: tuple[float, ...]) -> Any:
    """A ``LINE_LIST`` marker drawing each closed polygon of ``loops`` (vertices ``(n, 2)``)."""
    T = _t
    M = T("visualization_msgs/msg/Marker")
    pts = []
    for loop in loops:
        ring = [_point(x, y) for x, y in np.asarray(loop, float).tolist()]
        for i, a in enumerate(ring):
            pts += [a, ring[i + 1 - len(ring)]]
    pose = T("geometry_msgs/msg/Pose")(position=_point(0.0, 0.0), orientation=_yaw(0.0))
    return M(
        header=header(ns),
        ns=ns_name,
        id=int(ident),
        type=M.LINE_LIST,
        action=M.ADD,
        pose=pose,
        scale=T("geometry_msgs/msg/Vector3")(x=0.02, y=0.0, z=0.0),
        color=_color(*color),
        lifetime=T("builtin_interfaces/msg/Duration")(sec=0, nanosec=0),
        frame_locked=False,
        points=pts,
        colors=[],
        texture_resource="",
        texture=T("sensor_msgs/msg/CompressedImage")(header=header(ns), format="", data=np.zeros(0, np.uint8)),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=T("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )


def marker_array(markers: list[Any]) -> Any:
    return _t(MARKERS)(markers=markers)


# ------------------------------------------------------------------------------------------------ parsers


def goal_from_pose(msg: Any) -> tuple[np.ndarray, str, int]:
    """``(head-point goal (2,), frame, stamp ns)`` of a ``PoseStamped``."""
    p = msg.pose.position
    return np.array([float(p.x), float(p.y)]), str(msg.header.frame_id), stamp_ns(msg.header.stamp)


def state_from_odometry(msg: Any, ell: float) -> tuple[np.ndarray, str, int]:
    """``(head-point state (3,), frame, stamp ns)`` of an ``Odometry`` whose pose is the axle centre."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    th = yaw_of(q)
    x = np.array([float(p.x) + ell * math.cos(th), float(p.y) + ell * math.sin(th), th])
    return x, str(msg.header.frame_id), stamp_ns(msg.header.stamp)
