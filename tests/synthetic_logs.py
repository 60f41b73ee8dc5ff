"""Hand-built RunLogs for the metrics, plots and file tests (no controller involved)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drmpc.log import RunLog
from drmpc.scenario import AgentSpec, ControllerSpec, ObstacleSpec, RobotSpec, Scenario, WeightsSpec


def box_robot(size: float = 1.0, **kw: float) -> RobotSpec:
    """A square body of side ``size`` centred on the head point."""
    h = size / 2.0
    return RobotSpec(footprint=((-h, -h), (h, -h), (h, h), (-h, h)), **kw)


def square(cx: float, cy: float, size: float = 1.0) -> tuple[tuple[float, float], ...]:
    h = size / 2.0
    return ((cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h))


def make_log(
    states: np.ndarray,
    inputs: np.ndarray | None = None,
    *,
    robots: Sequence[RobotSpec] | None = None,
    obstacles: Sequence[Sequence[tuple[float, float]]] = (),
    goals: Sequence[tuple[float, float]] | None = None,
    workspace: tuple[float, float, float, float] = (-10.0, 10.0, -10.0, 10.0),
    params: dict | None = None,
    report: dict | None = None,
    status: np.ndarray | None = None,
    solve_ms: np.ndarray | None = None,
    iterations: np.ndarray | None = None,
    Q: float = 1.0,
    R: tuple[float, float] = (0.1, 0.1),
    d_min: float = 0.05,
    horizon: int = 3,
    dt: float = 0.5,
    name: str = "synthetic",
    method: str = "robust",
) -> RunLog:
    X = np.asarray(states, float)
    A, T1 = X.shape[0], X.shape[1]
    T = T1 - 1
    robots = list(robots) if robots is not None else [box_robot() for _ in range(A)]
    goals = list(goals) if goals is not None else [(float(X[i, -1, 0]), float(X[i, -1, 1])) for i in range(A)]
    agents = tuple(
        AgentSpec(id=f"r{i + 1}", start=tuple(float(v) for v in X[i, 0]), goal=goals[i], robot=robots[i])
        for i in range(A)
    )
    obs = tuple(ObstacleSpec(id=f"o{m + 1}", vertices=tuple(v)) for m, v in enumerate(obstacles))
    sc = Scenario(
        name=name,
        dt=dt,
        horizon=horizon,
        steps=T,
        workspace=workspace,
        agents=agents,
        obstacles=obs,
        controller=ControllerSpec(d_min=d_min, weights=WeightsSpec(Q=Q, R=R)),
    )
    U = np.zeros((A, T, 2)) if inputs is None else np.asarray(inputs, float)
    plans = np.repeat(X[:, :T, None, :], horizon + 1, axis=2)
    plans[..., 0] += np.linspace(0.0, 0.3, horizon + 1)
    return RunLog(
        scenario=sc,
        method=method,
        states=X,
        inputs=U,
        disturbance=np.zeros((A, T, 3)),
        plans=plans,
        solve_ms=np.full((A, T), 2.0) if solve_ms is None else np.asarray(solve_ms, float),
        iterations=np.full((A, T), 7, dtype=int) if iterations is None else np.asarray(iterations),
        status=np.full((A, T), "ok", dtype=object) if status is None else np.asarray(status, dtype=object),
        params={} if params is None else params,
        report={} if report is None else report,
    )


def stationary(positions: Sequence[tuple[float, float, float]], steps: int) -> np.ndarray:
    """States ``(A, steps+1, 3)`` of agents that stay where they are."""
    P = np.asarray(positions, float)
    return np.repeat(P[:, None, :], steps + 1, axis=1)


def four_agent_log(steps: int = 12, seed: int = 0) -> RunLog:
    """Four agents crossing between two obstacles, with alpha/rho params and a few out-of-bound inputs."""
    rng = np.random.default_rng(seed)
    A = 4
    X = np.zeros((A, steps + 1, 3))
    goals = []
    for i in range(A):
        ang = i * np.pi / 2
        s = 3.0 * np.array([np.cos(ang), np.sin(ang)])
        g = -s
        goals.append((float(g[0]), float(g[1])))
        lam = np.linspace(0.0, 1.0, steps + 1)
        side = np.array([-s[1], s[0]]) / 3.0
        X[i, :, :2] = s + (g - s) * lam[:, None] + 1.0 * np.sin(np.pi * lam)[:, None] * side
        X[i, :, 2] = np.arctan2(g[1] - s[1], g[0] - s[0])
    U = np.stack([rng.uniform(-0.9, 0.9, (A, steps)), rng.uniform(-1.4, 1.4, (A, steps))], axis=-1)
    robot = RobotSpec()
    params = {
        "agents": {f"r{i + 1}": {"alpha": 0.4, "rho": robot.rho, "k_f": 0.5} for i in range(A)},
        "d_min": 1e-4,
    }
    return make_log(
        X,
        U,
        robots=[robot] * A,
        obstacles=[square(0.0, 1.5, 0.4), ((-0.25, -1.7), (0.25, -1.7), (0.0, -1.3))],
        goals=goals,
        params=params,
        report={"all_pass": True},
        d_min=1e-4,
        horizon=4,
        dt=0.6,
        name="four",
    )
