"""The disturbed robots the controllers drive."""

from __future__ import annotations

import zlib
from collections.abc import Callable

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

    ``draw_every = k > 1`` is the plant of a controller that runs k times faster than the disturbance
    period (``scenario.dt`` is then the control period, the period of W is ``k * scenario.dt``): each draw
    from W is made at the first of k consecutive steps, from the same stream as with k = 1, and ``w / k`` is
    added at each of the k steps, so every rate sees the same w(0), w(1), ... per period, spread evenly over
    it. The adversarial draw is made at the first step's nominal next poses and held for the period.
    :attr:`draws` keeps the draws per agent (each of them once).
    """

    def __init__(self, scenario: Scenario, draw_every: int = 1) -> None:
        if int(draw_every) != draw_every or draw_every < 1:
            raise ValueError(f"draw_every must be a positive integer, got {draw_every!r}")
        self.scenario = scenario
        self.draw_every = int(draw_every)
        self.rngs = [agent_rng(scenario, a.id) for a in scenario.agents]
        self.ells = [a.robot.offset for a in scenario.agents]
        self.bodies = [a.body for a in scenario.agents]
        self.obstacles = [o.polytope for o in scenario.obstacles]
        A = len(self.rngs)
        #: every agent's draws from W, one per disturbance period
        self.draws: list[list[np.ndarray]] = [[] for _ in range(A)]
        self._calls = [0] * A

    def _held(self, i: int, draw: Callable[[], np.ndarray]) -> np.ndarray:
        """Agent i's disturbance for this step: a new draw at the first step of a period, ``draw / k`` always."""
        if self._calls[i] % self.draw_every == 0:
            self.draws[i].append(draw())
        self._calls[i] += 1
        w = self.draws[i][-1]
        return w if self.draw_every == 1 else w / self.draw_every

    def disturbance(self, i: int) -> np.ndarray:
        sc = self.scenario

        def draw() -> np.ndarray:
            w = sample_disturbance(self.rngs[i], sc.disturbance.position, sc.disturbance.heading, sc.plant.draw)
            return w * sc.plant.scale

        return self._held(i, draw)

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
        if self._calls[0] % self.draw_every == 0:
            fresh = self._adversarial(nominal)
            return np.array([self._held(i, lambda i=i: fresh[i]) for i in range(A)])
        return np.array([self._held(i, lambda: np.zeros(3)) for i in range(A)])

    def _adversarial(self, nominal: np.ndarray) -> np.ndarray:
        sc = self.scenario
        A = len(self.rngs)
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
