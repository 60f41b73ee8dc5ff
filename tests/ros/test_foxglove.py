"""drmpc run --foxglove: the live channels on a Foxglove WebSocket server (loopback) and, as a by-product, an
MCAP whose messages are byte for byte those of ``drmpc export`` for the same run."""

from __future__ import annotations

import base64
import json
import os
import socket
import time
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("foxglove", reason='needs the foxglove extra: pip install "drmpc[foxglove]"')
pytest.importorskip("rosbags")
pytest.importorskip("mcap")

from mcap.reader import make_reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from drmpc.cli import main  # noqa: E402
from drmpc.design import derive_params  # noqa: E402
from drmpc.ros import LiveView  # noqa: E402
from drmpc.run import run  # noqa: E402
from drmpc.scenario import load_scenario  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)


def flat(msg) -> list[float]:
    if hasattr(msg, "pose"):
        p, q = msg.pose.position, msg.pose.orientation
        return [p.x, p.y, q.z, q.w]
    return [v for pt in msg.polygon.points for v in (pt.x, pt.y)]


def messages(path) -> dict[str, list[tuple[int, bytes, dict]]]:
    out: dict[str, list[tuple[int, bytes, dict]]] = {}
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time, message.data, dict(channel.metadata)))
    return out


def test_run_foxglove_writes_the_live_channels_as_mcap_equal_to_the_export(tmp_path):
    out = tmp_path / "run"
    T = 3
    argv = ["run", "paper", "--steps", str(T), "--foxglove", "--foxglove-port", "0", "--no-figures", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    live = messages(out / "live.mcap")
    assert main(["export", str(out), "--mcap", str(tmp_path / "export.mcap")]) == 0
    exported = messages(tmp_path / "export.mcap")
    for a in ("a1", "a2", "a3", "a4"):
        for topic in (f"/{a}/pose", f"/{a}/body", f"/{a}/cmd_vel", f"/{a}/plan"):
            got = live[topic]
            assert [t for t, _, _ in got] == [round(k * 0.6e9) for k in range(T)]  # the run's clock, from 0
            assert got[0][2] == exported[topic][0][2]  # rosbag2's metadata: QoS profile and type hash
            ref = [d for _, d, _ in exported[topic][:T]]
            if topic.endswith(("cmd_vel", "plan")):
                assert [d for _, d, _ in got] == ref, topic  # the same bytes
            else:  # the live pose is the plan's first state: the measured one to the solver's equality tolerance
                kind = "geometry_msgs/msg/PoseStamped" if topic.endswith("pose") else "geometry_msgs/msg/PolygonStamped"
                for (_, d, _), r in zip(got, ref, strict=True):
                    assert np.allclose(flat(TS.deserialize_cdr(d, kind)), flat(TS.deserialize_cdr(r, kind)), atol=1e-9)
    assert len(live["/drmpc/markers"]) == T and len(live["/tf"]) == 4 * T


def ws_frames(port: int, timeout: float = 10.0):
    """A minimal WebSocket client (RFC 6455) yielding the server's text frames as JSON."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            "Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n"
        ).encode()
    )
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(4096)
    head, buf = buf.split(b"\r\n\r\n", 1)
    assert b" 101 " in head.split(b"\r\n")[0], head

    def need(n: int) -> bytes:
        nonlocal buf
        while len(buf) < n:
            buf += s.recv(65536)
        out, buf = buf[:n], buf[n:]
        return out

    try:
        while True:
            b0, b1 = need(2)
            n = b1 & 0x7F
            if n == 126:
                n = int.from_bytes(need(2), "big")
            elif n == 127:
                n = int.from_bytes(need(8), "big")
            data = need(n)
            if b0 & 0x0F == 1:
                yield json.loads(data)
    finally:
        s.close()


def test_the_server_advertises_the_ros_channels_on_loopback():
    sc = replace(load_scenario("paper"), steps=1)
    results = []
    run(sc, progress=lambda t, T, res: results.append(res))
    view = LiveView(sc, derive_params(sc)[0], port=0)
    try:
        view.step(0, 1, results[0])
        t_end = time.time() + 10
        seen = {}
        for msg in ws_frames(view.port):
            if msg.get("op") == "advertise":
                seen.update({c["topic"]: c for c in msg["channels"]})
            if "/a1/pose" in seen or time.time() > t_end:
                break
        ch = seen["/a1/pose"]
        assert ch["encoding"] == "cdr" and ch["schemaName"] == "geometry_msgs/msg/PoseStamped"
        assert ch.get("schemaEncoding") == "ros2msg"
    finally:
        view.close()


def test_a_record_the_view_cannot_show_is_counted_and_does_not_raise():
    sc = replace(load_scenario("paper"), steps=1)
    view = LiveView(sc, derive_params(sc)[0], port=0)
    try:
        view.record("a1", 0, {"X": np.zeros((3, 3)), "u": [0.0]})  # a 1-element input: cmd_vel cannot be built
        assert view.failed == 1 and view.first_failure.startswith("a1@0: ")
        before = view.logged
        view.record("a1", 0, {"X": np.zeros((sc.horizon + 1, 3)), "u": [0.1, 0.0]})
        assert view.failed == 1 and view.logged - before == 6  # pose, plan, body, cmd_vel, tf, markers
    finally:
        view.close()
