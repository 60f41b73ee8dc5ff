"""Small scenarios and random polygons built directly from the dataclasses (no YAML needed)."""

from __future__ import annotations

import random
import socket

import numpy as np

from drmpc.core import box
from drmpc.core import geometry as geo
from drmpc.scenario import AgentSpec, DisturbanceSpec, ObstacleSpec, RobotSpec, Scenario

ROBOT = RobotSpec(
    offset=0.2,
    footprint=tuple(map(tuple, box(0.4, 0.3, (-0.15, 0.0)).vertices)),
    v_max=1.0,
    omega_max=1.5,
)


def make_scenario(**over: object) -> Scenario:
    """Four robots crossing past two square obstacles (a small copy of the paper set-up)."""
    agents = (
        AgentSpec(id="a1", start=(0.0, 0.0, 0.785), goal=(4.5, 4.5), robot=ROBOT),
        AgentSpec(id="a2", start=(4.5, 0.0, 2.356), goal=(0.0, 4.5), robot=ROBOT),
        AgentSpec(id="a3", start=(4.5, 4.5, -2.356), goal=(0.0, 0.0), robot=ROBOT),
        AgentSpec(id="a4", start=(0.0, 4.5, -0.785), goal=(4.5, 0.0), robot=ROBOT),
    )
    obstacles = (
        ObstacleSpec(id="O1", vertices=((1.2, 2.6), (1.9, 2.6), (1.9, 3.3), (1.2, 3.3))),
        ObstacleSpec(id="O2", vertices=((2.6, 1.2), (3.3, 1.2), (3.3, 1.9), (2.6, 1.9))),
    )
    kw: dict[str, object] = dict(
        name="mini",
        dt=0.6,
        horizon=12,
        steps=40,
        seed=0,
        workspace=(-1.0, 6.0, -1.0, 6.0),
        disturbance=DisturbanceSpec(position=0.005, heading=0.002),
        robot=ROBOT,
        agents=agents,
        obstacles=obstacles,
    )
    kw.update(over)
    return Scenario(**kw)  # type: ignore[arg-type]


def random_convex(rng: np.random.Generator, n: int = 8, scale: float = 1.0, center=(0.0, 0.0)) -> geo.Polytope:
    pts = rng.normal(size=(n, 2)) * scale + np.asarray(center)
    return geo.from_vertices(geo.convex_hull(pts))


def free_port_block(n: int) -> int:
    """A base port with base .. base + n - 1 all free on 127.0.0.1 now, for configs with consecutive ports
    (``zenoh-config --base-port``): drawn below Linux's ephemeral range (32768-60999), so that no outgoing
    connection of a concurrent test takes one of them (one free port plus its neighbours did collide in CI)."""
    rng = random.Random()
    for _ in range(500):
        base = rng.randrange(20000, 32768 - n)
        socks: list[socket.socket] = []
        try:
            for k in range(n):
                sk = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                socks.append(sk)
                sk.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for sk in socks:
                sk.close()
    raise RuntimeError(f"no block of {n} free ports found")


#: two robots driving straight at each other under CAPF with every repulsion and consensus gain zero: nothing
#: steers them apart, so they drive through each other to their goals (reached, but collided)
HEAD_ON = {
    "name": "headon",
    "dt": 0.6,
    "horizon": 8,
    "steps": 14,
    "workspace": [-3.0, 3.0, -2.0, 2.0],
    "agents": [
        {"id": "a1", "start": [-2.0, 0.0, 0.0], "goal": [2.0, 0.0]},
        {"id": "a2", "start": [2.0, 0.0, 3.1416], "goal": [-2.0, 0.0]},
    ],
    "controller": {"capf": {"k_a": 1.0, "k_c": 0.0, "k_r": 0.0, "influence": 0.1, "swirl": 0.0}},
}


def team_after_step0(sc: Scenario):
    """A started DistributedTeam of ``sc`` after its closed-loop step 0: (team, step-0 results, the states at
    t = 1 without disturbance)."""
    from drmpc.core import step_np
    from drmpc.run import DistributedTeam

    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    states = np.array([a.start_array for a in sc.agents])
    r0 = team.step(0, states)
    nxt = np.array([step_np(ag.model, states[i], r0[i].u, ag.p.ell, sc.dt) for i, ag in enumerate(team.agents)])
    return team, r0, nxt
