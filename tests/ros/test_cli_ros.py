"""The --ros flags are checked before anything starts (exit 2, the flag named); an agent without a router
still runs (Zenoh keeps trying) and says so."""

from __future__ import annotations

import pytest

from drmpc.cli import main


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["launch", "paper", "--ros", "--ros-domain", "300"], "--ros-domain: a ROS domain id"),
        (["launch", "paper", "--ros", "--ros-router", "localhost:7447"], "--ros-router: expected a Zenoh endpoint"),
        (["launch", "paper", "--ros-domain", "3"], "add --ros"),
        (["agent", "paper", "--id", "a1", "--ros-router", "tcp/127.0.0.1:7447"], "add --ros"),
    ],
)
def test_bad_ros_flags_are_refused_before_anything_starts(argv, needle, capsys):
    pytest.importorskip("zenoh")
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_an_agent_without_a_router_runs_and_says_so(capsys):
    pytest.importorskip("zenoh")
    pytest.importorskip("rosbags")
    from drmpc.run.distributed.launch import free_ports

    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"  # nothing listens there
    argv = ["agent", "crossing", "--id", "east", "--ros", "--ros-router", ep, "--initial", "local", "--steps", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"no Zenoh router at {ep} yet" in out and '"router_reached_at_start": false' in out
