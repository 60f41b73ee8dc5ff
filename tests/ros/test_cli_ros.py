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


def test_an_agent_without_a_router_runs_and_says_so(capsys, tmp_path):
    pytest.importorskip("zenoh")
    pytest.importorskip("rosbags")
    from dataclasses import replace

    import yaml

    from drmpc.core import plain
    from drmpc.run.distributed.launch import free_ports
    from drmpc.scenario import load_scenario

    # alone, the agent waits network.first_deadline for its neighbours before it stops: 1 s, not the default 10
    sc = load_scenario("crossing")
    sc = replace(sc, network=replace(sc.network, first_deadline=1.0))
    scen = tmp_path / "crossing.yaml"
    scen.write_text(yaml.safe_dump(plain(sc.to_dict(), finite=False), sort_keys=False), encoding="utf-8")
    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"  # nothing listens there
    argv = ["agent", str(scen), "--id", "east", "--ros", "--ros-router", ep, "--initial", "local", "--steps", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"no Zenoh router at {ep} yet" in out and '"router_reached_at_start": false' in out
    assert '"publish_ms_median": ' in out and '"publish_ms_median": null' not in out  # it published anyway
