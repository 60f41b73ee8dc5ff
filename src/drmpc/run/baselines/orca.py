"""ORCA: optimal reciprocal collision avoidance (RVO2, through the ``pyrvo`` bindings) on the head points.

The peer a user would pick instead of a DMPC (docs/formulation.md §10). At each of its control steps
(period ``h = dt / k``, :mod:`drmpc.run.baselines.common`):

* every robot is an RVO2 agent at its **measured head point**, a disc of radius ``rho_i + d_min / 2``
  (``rho_i`` the body's radius about the head point, so the disc encloses the body whatever the heading;
  two discs apart means the bodies at least d_min apart), with its **actual** head-point velocity
  ``B(theta_i) u_i`` of the previous step as current velocity (ORCA's reciprocity assumes it);
* the obstacles are RVO2 polygon obstacles (``add_obstacle``, counter-clockwise, ``process_obstacles`` once):
  the true polygons grown by ``d_min / 2`` (:meth:`drmpc.core.Polytope.grow`); the workspace is a negative
  obstacle (clockwise) grown by the smallest disc radius, so a disc kept inside it keeps its head point in
  the workspace;
* the preferred velocity points at the goal, ``g - p`` capped at the preferred speed (RVO2's examples: the
  unit vector toward the goal, shorter within 1 m), plus RVO2's perturbation against the deadlocks of
  perfect symmetry (its examples add a vector of uniform random angle and length uniform in [0, 1e-4] m/s;
  here the length is uniform in [0, ``perturbation``], seeded from the scenario, and fades out within one
  disc radius of the goal);
* one ``do_step`` gives every agent's new ORCA velocity v_i; the unicycle executes it through the exact
  inverse of the head-point model with saturation, ``u_i = sat(B(theta_i)^-1 v_i)``
  (:class:`~drmpc.run.baselines.common.Saturation` records the commands before clipping).

ORCA's guarantee is for discs that move with the velocity it returned; saturation and the unicycle's
turning break it, and nothing here pretends otherwise: the verdict is the exact polygon geometry on the
closed-loop motion, like every method's. Compute time: ``do_step`` computes every agent's velocity (one LP
each), so each agent-step is charged the step's time divided by the number of agents.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...agents import AgentStep
from ...design import AgentParams, Report, derive_params
from ...errors import MissingExtra
from ...scenario import Scenario
from .common import Saturation, at_rate, head_velocity, planless_step, substeps_for


def import_pyrvo() -> Any:
    """The ``pyrvo`` module, or :class:`~drmpc.errors.MissingExtra` naming the ``peers`` extra."""
    try:
        import pyrvo
    except ImportError as exc:
        raise MissingExtra("peers", "pyrvo", "the orca method") from exc
    return pyrvo


@dataclass(frozen=True, kw_only=True)
class OrcaSettings:
    """ORCA's settings (RVO2's names). ``period``: the control period wanted [s] (the one used divides the
    sampling period, :func:`~drmpc.run.baselines.common.substeps_for`); ``neighbor_dist`` [m],
    ``max_neighbors``, ``time_horizon`` and ``time_horizon_obst`` [s] as in ``RVOSimulator``;
    ``pref_speed``: the preferred speed [m/s] (None: the robot's v_max); ``perturbation``: the largest length
    [m/s] of the random vector added to the preferred velocity.

    Tuned on paper, crossing, swap and circle8 (seeds 0-2 each, README "Peers"): RVO2's examples' time
    horizons (5 s, 10 s) made the robots crawl and deadlock the four-way crossing (circle8 at 5 s: 1.9 m
    driven in 19 s); 1 s deadlocked paper's diagonal pair in the gap between the obstacles and left circle8
    circling its centre; 2 s / 2 s reached every goal on paper, crossing and swap. Perturbation: RVO2's
    (1e-4 m/s) and 0.05 m/s left the symmetric crossings deadlocked on some seeds; 0.2 m/s resolved paper,
    crossing and swap, but on circle8 the eight discs jam in a ring round the centre (0 of 3 seeds by 19 s)
    and 0.3 m/s reached 2 of 3, 1.0 m/s 1 of 3, 0.7 m/s 3 of 3 (these three measured before the fade-out
    at the goal); 0.5 m/s reached every goal on all four scenes on every seed (circle8 in 11.3-18.2 s,
    paths 6.4-6.8 m; against 0.2 m/s: paper 9.6-12.3 s vs 10.6-10.8 s, crossing 5.3-5.4 s vs 5.4-6.5 s,
    swap 6.3-6.7 s vs 5.5-5.8 s, paths up to 0.35 m longer). Unfaded, the perturbation kept robots
    jittering up to 0.11 m round their goals (the suite's tolerance is 0.1 m). Periods 0.05 s and 0.1 s
    behaved alike; 0.1 s is the cheaper. A preferred speed of 0.6 m/s did not help (circle8 0 of 3)."""

    period: float = 0.1
    neighbor_dist: float = 15.0
    max_neighbors: int = 10
    time_horizon: float = 2.0
    time_horizon_obst: float = 2.0
    pref_speed: float | None = None
    perturbation: float = 0.5


def workspace_boundary(workspace: tuple[float, float, float, float], grow: float) -> list[tuple[float, float]]:
    """The workspace box grown by ``grow``, clockwise: an RVO2 negative obstacle (agents stay inside it)."""
    x0, x1, y0, y1 = (float(v) for v in workspace)
    x0, x1, y0, y1 = x0 - grow, x1 + grow, y0 - grow, y1 + grow
    return [(x0, y0), (x0, y1), (x1, y1), (x1, y0)]


class OrcaTeam:
    """The ORCA team controller (``start`` / ``step`` / ``close`` like the others), at its own rate:
    :attr:`substeps` control steps per sampling period of the scenario it was given."""

    method = "orca"

    def __init__(self, scenario: Scenario, settings: OrcaSettings | None = None) -> None:
        self.pyrvo = import_pyrvo()  # first: a missing extra fails before anything is derived
        self.settings = settings or OrcaSettings()
        self.substeps = substeps_for(scenario.dt, self.settings.period)
        self.base = scenario
        self.scenario = at_rate(scenario, self.substeps)
        robust_params, _ = derive_params(scenario, "robust")
        #: the robust controller's (terminal radii for the metrics and figures only)
        self.params: list[AgentParams] = robust_params
        st = self.settings
        h = self.scenario.dt
        d_min = float(scenario.controller.d_min)
        self.radii = [a.body.radius() + d_min / 2.0 for a in scenario.agents]
        self.report = Report()
        self.report.add(
            "C",
            "baseline with guarantees",
            False,
            f"ORCA (pyrvo, h = {h:g} s, time horizon {st.time_horizon:g} s / obstacles {st.time_horizon_obst:g} s, "
            f"discs {', '.join(f'{r:.3f}' for r in sorted(set(self.radii)))} m about the head points, "
            f"perturbation {st.perturbation:g} m/s): its guarantee is for discs that execute its velocities; "
            "the unicycle executes them through B(theta)^-1 with saturation, so no guarantee applies",
        )
        self.report.notes.append("orca: terminal radii shown are the robust controller's, for comparison only")
        self.goals = np.array([a.goal for a in scenario.agents], float).reshape(-1, 2)
        self.ells = [float(a.robot.offset) for a in scenario.agents]
        self.pref_speed = [
            float(st.pref_speed) if st.pref_speed is not None else float(a.robot.v_max) for a in scenario.agents
        ]
        self.saturation = Saturation(scenario)
        self.rng = np.random.default_rng([int(scenario.seed), zlib.crc32(b"orca")])
        self.sim: Any = None
        self.velocities = np.zeros((scenario.n_agents, 2))
        self.build_s = 0.0

    def _build(self) -> Any:
        st, sc = self.settings, self.base
        sim = self.pyrvo.RVOSimulator(
            float(self.scenario.dt),
            float(st.neighbor_dist),
            int(st.max_neighbors),
            float(st.time_horizon),
            float(st.time_horizon_obst),
            float(max(self.radii)),
            float(max(self.pref_speed)),
        )
        for i, a in enumerate(sc.agents):
            sim.add_agent(
                tuple(float(x) for x in a.start_array[:2]),
                float(st.neighbor_dist),
                int(st.max_neighbors),
                float(st.time_horizon),
                float(st.time_horizon_obst),
                float(self.radii[i]),
                float(a.robot.v_max),
            )
        grow = float(sc.controller.d_min) / 2.0
        for o in sc.obstacles:
            poly = o.polytope.grow(grow)  # counter-clockwise, as RVO2 wants an obstacle
            sim.add_obstacle([(float(x), float(y)) for x, y in poly.vertices])
        sim.add_obstacle(workspace_boundary(sc.workspace, min(self.radii)))
        sim.process_obstacles()
        return sim

    def start(self) -> None:
        t0 = time.perf_counter()
        self.sim = self._build()
        self.build_s = time.perf_counter() - t0

    def close(self) -> None:
        self.sim = None

    def preferred_velocity(self, i: int, p: np.ndarray) -> np.ndarray:
        """Toward the goal, ``g - p`` capped at the preferred speed, plus RVO2's random perturbation, scaled
        by ``min(1, |g - p| / r_i)`` (r_i the disc radius) so that it fades out at the goal: the noise breaks
        symmetric meetings, and unscaled it keeps a robot jittering about 0.1 m round its goal."""
        e = self.goals[i] - np.asarray(p, float)
        n = float(np.hypot(e[0], e[1]))
        v = e if n <= self.pref_speed[i] else e * (self.pref_speed[i] / n)
        ang = 2.0 * np.pi * self.rng.random()
        size = self.settings.perturbation * min(1.0, n / self.radii[i]) * self.rng.random()
        return v + size * np.array([np.cos(ang), np.sin(ang)])

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]:
        if self.sim is None:
            self.start()
        states = np.asarray(states, float)
        sim, A = self.sim, len(states)
        t0 = time.perf_counter()
        for i in range(A):
            sim.set_agent_position(i, (float(states[i, 0]), float(states[i, 1])))
            sim.set_agent_velocity(i, (float(self.velocities[i, 0]), float(self.velocities[i, 1])))
            sim.set_agent_pref_velocity(i, tuple(float(x) for x in self.preferred_velocity(i, states[i, :2])))
        sim.do_step()
        wanted = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(A)], float)
        out: list[tuple[np.ndarray, float]] = [
            self.saturation.input(i, float(states[i, 2]), wanted[i]) for i in range(A)
        ]
        ms = (time.perf_counter() - t0) * 1e3 / max(A, 1)
        N, h = self.scenario.horizon, self.scenario.dt
        steps: list[AgentStep] = []
        for i, ag in enumerate(self.base.agents):
            u, violation = out[i]
            self.velocities[i] = head_velocity(float(states[i, 2]), u, self.ells[i])  # what the robot does
            steps.append(
                planless_step(
                    ag.id,
                    t,
                    states[i],
                    u,
                    N,
                    ms=ms,
                    status="ok",
                    extra={"violation_before_clipping": violation, "orca_speed": float(np.hypot(*wanted[i])), "h": h},
                )
            )
        return steps

    def meta(self) -> dict[str, Any]:
        """``meta["controller"]`` of the run: the settings, the rate and the commands before clipping."""
        st = self.settings
        return {
            "name": "orca",
            "period": float(self.scenario.dt),
            "substeps": int(self.substeps),
            "settings": {k: getattr(st, k) for k in st.__dataclass_fields__},
            "radii": [float(r) for r in self.radii],
            **self.saturation.meta(),
        }
