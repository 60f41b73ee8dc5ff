"""The disturbed robots the controllers drive."""

from __future__ import annotations

import zlib

import numpy as np

from ..core import rk4_np, step_np
from ..scenario import Scenario
from .disturbance import adversarial_disturbance, sample_disturbance


def agent_rng(scenario: Scenario, agent_id: str) -> np.random.Generator:
    """The disturbance stream of one agent: seeded by the scenario seed and the agent's id only, so a robot
    running in its own process draws exactly what the simulator draws for it."""
    return np.random.default_rng([int(scenario.seed), zlib.crc32(agent_id.encode())])


class Plant:
    """The disturbed robots: xi(t+1) = f(xi(t), u(t)) + w(t), w drawn from scale x W.

    ``uniform`` and ``bound`` draws use one stream per agent (:func:`agent_rng`), so :meth:`step` gives a
    robot in its own process exactly what :meth:`step_all` gives it here. The ``adversarial`` draw depends
    on every robot's pose and is only available through :meth:`step_all`.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.rngs = [agent_rng(scenario, a.id) for a in scenario.agents]
        self.ells = [a.robot.offset for a in scenario.agents]
        self.bodies = [a.body for a in scenario.agents]
        self.obstacles = [o.polytope for o in scenario.obstacles]

    def disturbance(self, i: int) -> np.ndarray:
        sc = self.scenario
        w = sample_disturbance(self.rngs[i], sc.disturbance.position, sc.disturbance.heading, sc.plant.draw)
        return w * sc.plant.scale

    def nominal(self, i: int, xi: np.ndarray, u: np.ndarray) -> np.ndarray:
        sc = self.scenario
        if sc.plant.integrator == "rk4":
            return rk4_np(xi, u, self.ells[i], sc.dt)
        return step_np(sc.plant.integrator, xi, u, self.ells[i], sc.dt)  # "exact" (closed-form arc) or "euler"

    def step(self, i: int, xi: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nxt = self.nominal(i, xi, u)
        w = self.disturbance(i)
        return nxt + w, w

    def step_all(self, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every robot one step: ``(next states (A, 3), disturbances (A, 3))``.

        The adversarial draw looks at the nominal next poses of all robots and pushes each toward its
        nearest threat (:func:`drmpc.design.tube.adversarial_disturbance`).
        """
        sc = self.scenario
        A = len(self.rngs)
        if sc.plant.draw != "adversarial":
            out = [self.step(i, states[i], inputs[i]) for i in range(A)]
            return np.array([o[0] for o in out]), np.array([o[1] for o in out])
        nominal = np.array([self.nominal(i, states[i], inputs[i]) for i in range(A)])
        w = self.disturbances(nominal)
        return nominal + w, w

    def disturbances(self, nominal: np.ndarray) -> np.ndarray:
        """Every robot's w ``(A, 3)`` for the nominal next poses ``nominal (A, 3)``, from the scenario's draw
        (the adversarial draw pushes each robot toward its nearest threat at those poses)."""
        sc = self.scenario
        A = len(self.rngs)
        if sc.plant.draw != "adversarial":
            return np.array([self.disturbance(i) for i in range(A)])
        w = np.zeros((A, 3))
        for i in range(A):
            w[i], _ = adversarial_disturbance(
                i,
                nominal,
                self.bodies,
                self.obstacles,
                sc.workspace,
                sc.controller.d_min,
                sc.disturbance.position,
                sc.disturbance.heading,
                self.rngs[i],
                jitter=np.deg2rad(sc.plant.jitter),
            )
        return w * sc.plant.scale
