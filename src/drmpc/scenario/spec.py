"""The frozen scenario spec: the dataclasses every other module reads, their constants, and the writer.

The dataclasses below are the contract between the scenario file and every other module. They are built by
:func:`drmpc.scenario.load_scenario` (which checks everything before any solve) and written back to the
scenario-file schema by :meth:`Scenario.to_dict` (``load_scenario(s.to_dict()) == s``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import Polytope, box, from_vertices
from .budget import budget_doc

#: controller methods a scenario may name (``controller.method``); the others are the baselines and peers of §10
METHODS: tuple[str, ...] = ("robust", "nominal", "capf", "centralized", "orca", "cbf")
#: error tubes (``controller.tube``): §3 componentwise bound (default) or the generic Lipschitz bound
TUBES: tuple[str, ...] = ("componentwise", "lipschitz")
#: how the t = 0 plan is found (``controller.initial_plan``), §9
INITIAL_PLANS: tuple[str, ...] = ("auto", "joint", "sequential", "stationary")
#: terminal modes (``controller.terminal.mode``), §7 and §9
TERMINAL_MODES: tuple[str, ...] = ("auto", "strict", "hold")
#: route guidance (``controller.route``), §9.1: auto = on for an agent whose goal is beyond the horizon's
#: reach, or whose straight line to its goal an obstacle blocks when the terminal set is not the strict one
ROUTES: tuple[str, ...] = ("auto", "on", "off")
#: the team schedule (``controller.schedule``), §9.1: auto = in the hold mode with routing and no team roundabout
SCHEDULES: tuple[str, ...] = ("auto", "on", "off")
#: plant integrators (``plant.integrator``): the closed-form arc (default), the paper's Euler step, RK4
INTEGRATORS: tuple[str, ...] = ("exact", "euler", "rk4")
#: prediction models (``controller.model``): the closed-form arc (default) or the paper's Euler step, §1
MODELS: tuple[str, ...] = ("exact", "euler")
#: how the plant draws the disturbance from W (``plant.draw``)
DRAWS: tuple[str, ...] = ("uniform", "bound", "adversarial")


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """Physical parameters of one robot.

    ``footprint`` is the convex body polygon in the robot frame (origin at the head point, x along the
    heading), as counter-clockwise vertices.
    """

    offset: float = 0.2  # ell [m]
    footprint: tuple[tuple[float, float], ...] = ((-0.35, -0.15), (0.05, -0.15), (0.05, 0.15), (-0.35, 0.15))
    v_max: float = 1.0
    omega_max: float = 1.5
    #: acceleration limits [m/s^2, rad/s^2] (None: no limit): |u(k) - u(k-1)| <= (a_max, alpha_max) dt
    a_max: float | None = None
    alpha_max: float | None = None

    @property
    def body(self) -> Polytope:
        return from_vertices(self.footprint, what="footprint")

    @property
    def rho(self) -> float:
        """rho_bar = max_{y in B} ||y||: the body's radius about the head point."""
        return self.body.radius()


@dataclass(frozen=True, kw_only=True)
class AgentSpec:
    id: str
    start: tuple[float, float, float]  # head point x, y and heading theta [rad]
    goal: tuple[float, float]  # head point goal p_r
    robot: RobotSpec

    @property
    def body(self) -> Polytope:
        return self.robot.body

    @property
    def start_array(self) -> np.ndarray:
        return np.array(self.start, dtype=float)

    @property
    def goal_array(self) -> np.ndarray:
        return np.array(self.goal, dtype=float)


@dataclass(frozen=True, kw_only=True)
class ObstacleSpec:
    id: str
    vertices: tuple[tuple[float, float], ...]  # counter-clockwise after loading

    @property
    def polytope(self) -> Polytope:
        return from_vertices(self.vertices, what=f"obstacle {self.id}")


#: the default disturbance as a rate (per second): the paper's 5 mm and 2 mrad per 0.6 s step. A scenario that
#: does not give ``disturbance`` (or one of its two numbers) gets this rate times its dt per step, so a faster
#: sample time does not triple the bound per second (docs/formulation.md §2)
DEFAULT_DISTURBANCE_RATE = (0.005 / 0.6, 0.002 / 0.6)


@dataclass(frozen=True, kw_only=True)
class DisturbanceSpec:
    """The bounded set W = {w : ||w_p|| <= position, |w_theta| <= heading} (per step). The field defaults are
    the paper's numbers at its dt = 0.6 s; :meth:`for_dt` is the default at another sample time."""

    position: float = 0.005
    heading: float = 0.002

    @classmethod
    def for_dt(cls, dt: float) -> DisturbanceSpec:
        """The default W at sample time ``dt``: :data:`DEFAULT_DISTURBANCE_RATE` times dt."""
        return cls(position=DEFAULT_DISTURBANCE_RATE[0] * float(dt), heading=DEFAULT_DISTURBANCE_RATE[1] * float(dt))


@dataclass(frozen=True, kw_only=True)
class PlantSpec:
    """How the simulated plant moves.

    ``integrator``: ``exact`` (the closed-form motion under zero-order hold, default), ``euler`` (the paper's
    step) or ``rk4`` (the exact motion integrated numerically); when it differs from ``controller.model``
    the model mismatch counts against W (condition 0a). ``draw``: ``uniform`` in W, ``bound`` (always on the
    boundary of W) or ``adversarial`` (on the boundary, pushing each robot toward its nearest obstacle,
    neighbour or wall, see :func:`drmpc.design.tube.adversarial_disturbance`). ``jitter`` [degrees] turns the
    adversarial push by a random angle in ``[-jitter, jitter]`` (seeded; 0: deterministic). ``scale``
    multiplies the bounds the plant draws from (``> 1`` means a disturbance larger than the controller
    assumes: the guarantees then do not hold and the report says so).
    """

    integrator: str = "exact"
    draw: str = "uniform"
    scale: float = 1.0
    jitter: float = 15.0


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """Injected solver failures (testing the fallback of docs/formulation.md §9).

    ``fail``: ``(agent id, first step, last step)`` ranges at which that agent's solve is forced to fail;
    ``probability``: every other solve also fails with this probability, drawn from a seeded stream per agent
    (scenario seed and agent id), so a run is reproducible.
    """

    fail: tuple[tuple[str, int, int], ...] = ()
    probability: float = 0.0


@dataclass(frozen=True, kw_only=True)
class CommunicationSpec:
    """``complete`` graph, an explicit undirected ``edges`` list, or every pair within ``radius``."""

    mode: str = "complete"
    edges: tuple[tuple[str, str], ...] = ()
    radius: float | None = None


@dataclass(frozen=True, kw_only=True)
class WeightsSpec:
    """Stage cost q ||p - p_r||^2 + r_v v^2 + r_w w^2 (+ r_dv dv^2 + r_dw dw^2 on the input changes within the
    plan and at its junction with kappa); terminal cost p_f ||p - p_r||^2 (``P=None``: auto). ``rate`` =
    (r_dv, r_dw), the input-rate weights (0: none)."""

    Q: float = 1.0
    R: tuple[float, float] = (0.1, 0.1)
    P: float | None = None
    rate: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True, kw_only=True)
class CompatibilitySpec:
    """Compatibility bound (eps_p, eps_theta). ``auto`` (None) uses ``factor`` x the §8 lower bound."""

    position: float | None = None
    heading: float | None = None
    factor: float = 1.7

    @property
    def auto(self) -> bool:
        return self.position is None and self.heading is None


@dataclass(frozen=True, kw_only=True)
class TerminalSpec:
    """Terminal ingredients. ``gain`` k_f and ``radius`` alpha: None means auto (chosen by §8).

    ``mode``: ``strict`` (terminal set about the goal: every guarantee, ISS too), ``hold`` (terminal set about the
    plan's own hold point: goals at any distance, collision-free and recursively feasible, no ISS) or ``auto``
    (strict when every strict condition passes, else hold; docs/formulation.md §7).
    """

    mode: str = "auto"
    gain: float | None = None
    radius: float | None = None


@dataclass(frozen=True, kw_only=True)
class SolverSpec:
    """NLP solver set-up. ``options`` are passed to the plugin verbatim (e.g. IPOPT options)."""

    name: str = "ipopt"
    tol: float = 1e-6
    max_iter: int = 300
    warm_start: bool = True
    options: tuple[tuple[str, Any], ...] = ()

    def options_dict(self) -> dict[str, Any]:
        return dict(self.options)


@dataclass(frozen=True, kw_only=True)
class CapfSpec:
    """Gains of the CAPF baseline (docs/formulation.md §10, ``controller.capf``), used only by ``method: capf``.

    Head-point velocity command ``-k_a (p_i - p_ri) - sum_j a_ij k_c ((p_i - p_j) - (p_ri - p_rj))`` plus, for
    every obstacle and agent whose exact polygon distance d to the robot's body is below ``influence`` D, the
    push ``k_r (D - d) (n + swirl n_cw)``: n is the unit vector between the closest points (away from the
    other set), ``k_r (D - d) n`` minus the gradient of the potential ``k_r/2 (D - d)^2``, and ``n_cw`` is n
    turned 90 degrees clockwise (a vortex term against the deadlocks of a pure gradient field; 0 turns it
    off). Units: k_a, k_c, k_r [1/s], influence [m], swirl [-]. The defaults were tuned on ``paper`` (see
    :mod:`drmpc.run.baselines.capf`).
    """

    k_a: float = 0.1
    k_c: float = 0.01
    k_r: float = 1.5
    influence: float = 1.4
    swirl: float = 1.0


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    method: str = "robust"
    d_min: float = 0.05
    weights: WeightsSpec = field(default_factory=WeightsSpec)
    compatibility: CompatibilitySpec = field(default_factory=CompatibilitySpec)
    terminal: TerminalSpec = field(default_factory=TerminalSpec)
    tube: str = "componentwise"  # or "lipschitz"
    initial_plan: str = "auto"  # "joint" (strict), "sequential", "stationary" (hold); auto: by the terminal mode
    require_guarantees: bool = True  # refuse to run when a §8 condition fails
    solve_budget: float | str | None = "auto"  # seconds per agent-step solve; "auto" = 0.8 dt, None: none
    model: str = "exact"  # prediction model: "exact" (closed-form arc) or "euler" (the paper's), §1
    intersample: bool = True  # margins cover the motion between samples (sigma, §5); False: sampled instants only
    route: str = "auto"  # route guidance of the cost's reference (§9.1): "auto", "on" or "off"
    schedule: str = "auto"  # the team schedule of the references (§9.1): "auto", "on" or "off"
    solver: SolverSpec = field(default_factory=SolverSpec)
    capf: CapfSpec = field(default_factory=CapfSpec)


@dataclass(frozen=True, kw_only=True)
class NetworkSpec:
    """Distributed runtime (``drmpc agent`` / ``drmpc launch``): how long an agent waits for its neighbours.

    ``deadline``: seconds an agent waits for its neighbours' plans of a step (after publishing its own, or
    after the step's start with a ``period``); a plan that misses it is replaced by the neighbour's last plan,
    shifted and grown (docs/formulation.md §4). ``first_deadline``: the same for the start (initial plan and step 0),
    while the peers are still joining. ``period``: wall-clock seconds per step (``None``: lockstep, every
    step starts as soon as the previous one is done; ``period: lockstep`` in files). ``stop_steps``: a
    neighbour whose process is lost comes to rest within this many steps of its last plan (its base's command
    timeout); ``None`` (``never``): its reachable set keeps growing. ``start``: ``all`` (the start barrier waits
    for the whole team; an agent still missing after ``first_deadline`` aborts the run, nobody moves) or
    ``partial`` (after ``first_deadline`` the agents that are up start; each never-seen agent is a parked
    obstacle at its start: docs/formulation.md §4.4).
    """

    deadline: float = 0.5
    first_deadline: float = 10.0
    period: float | None = None
    stop_steps: int | None = 1
    start: str = "all"


@dataclass(frozen=True, kw_only=True)
class Scenario:
    name: str
    description: str = ""
    dt: float = 0.6
    horizon: int = 12
    steps: int = 40
    seed: int = 0
    workspace: tuple[float, float, float, float] = (-10.0, 10.0, -10.0, 10.0)
    #: None (the default) becomes :meth:`DisturbanceSpec.for_dt` of this dt
    disturbance: DisturbanceSpec = None  # type: ignore[assignment]
    robot: RobotSpec = field(default_factory=RobotSpec)
    agents: tuple[AgentSpec, ...] = ()
    obstacles: tuple[ObstacleSpec, ...] = ()
    communication: CommunicationSpec = field(default_factory=CommunicationSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    network: NetworkSpec = field(default_factory=NetworkSpec)
    faults: FaultSpec = field(default_factory=FaultSpec)

    def __post_init__(self) -> None:
        if self.disturbance is None:
            object.__setattr__(self, "disturbance", DisturbanceSpec.for_dt(self.dt))

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    @property
    def agent_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.agents)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain document with every default filled in (what ``scenario.yaml`` holds).

        Only Python ``str``, ``int``, ``float``, ``bool``, ``list`` and ``dict`` appear, in the scenario-file
        schema, and ``load_scenario(s.to_dict()) == s``. A box footprint is written as its box (short numbers,
        no float noise), any other as its polygon, and every agent lists its full robot parameters.
        """
        return _scenario_document(self)

    def fingerprint(self) -> str:
        """Short stable hash of the filled-in scenario (identifies a run's set-up across processes)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), default=float)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


#: two goals closer than this [m] count as the same goal
GOAL_TOLERANCE = 1e-9


def format_failure(item: tuple[str, int, int]) -> str:
    """``('a2', 4, 6)`` -> ``'a2@4-6'`` (the inverse of :func:`drmpc.scenario.parse_failure`)."""
    aid, lo, hi = item
    return f"{aid}@{lo}" if lo == hi else f"{aid}@{lo}-{hi}"


# ---------------------------------------------------------------------------------------------------------
# writing: Scenario -> plain document (the inverse of loading)


def _plain(value: Any) -> Any:
    """Python scalar for a (possibly numpy) scalar option value."""
    return value.item() if isinstance(value, np.generic) else value


def _points_doc(vertices: tuple[tuple[float, float], ...]) -> list[list[float]]:
    return [[float(x), float(y)] for x, y in vertices]


def _auto_doc(value: float | None) -> float | str:
    return "auto" if value is None else float(value)


def _short(x: float) -> float:
    """``x`` with at most 12 significant digits (0.39999999999999997 -> 0.4)."""
    return float(f"{float(x):.12g}")


def _footprint_doc(vertices: tuple[tuple[float, float], ...]) -> dict[str, Any]:
    """``{box: {length, width, center}}`` when the footprint is the axis-aligned box those short numbers give
    back exactly (so a box written as a box stays one, without float noise), else ``{polygon: ...}``."""
    V = np.asarray(vertices, float)
    if len(V) == 4:
        lo, hi = V.min(axis=0), V.max(axis=0)
        length, width = _short(hi[0] - lo[0]), _short(hi[1] - lo[1])
        center = [_short((lo[0] + hi[0]) / 2.0), _short((lo[1] + hi[1]) / 2.0)]
        if length > 0 and width > 0:
            again = tuple((float(x), float(y)) for x, y in box(length, width, (center[0], center[1])).vertices)
            if again == tuple(vertices):
                return {"box": {"length": length, "width": width, "center": center}}
    return {"polygon": _points_doc(vertices)}


def _robot_doc(robot: RobotSpec) -> dict[str, Any]:
    return {
        "offset": float(robot.offset),
        "footprint": _footprint_doc(robot.footprint),
        "v_max": float(robot.v_max),
        "omega_max": float(robot.omega_max),
        "a_max": "none" if robot.a_max is None else float(robot.a_max),
        "alpha_max": "none" if robot.alpha_max is None else float(robot.alpha_max),
    }


def _communication_doc(c: CommunicationSpec) -> Any:
    if c.mode == "edges":
        return {"edges": [[str(a), str(b)] for a, b in c.edges]}
    if c.mode == "radius":
        return {"radius": _auto_doc(c.radius)}
    return c.mode


def _compatibility_doc(c: CompatibilitySpec) -> Any:
    if c.auto:
        return "auto" if c.factor == CompatibilitySpec().factor else {"factor": float(c.factor)}
    return {"position": _auto_doc(c.position), "heading": _auto_doc(c.heading)}


def _controller_doc(c: ControllerSpec) -> dict[str, Any]:
    w, t, s = c.weights, c.terminal, c.solver
    return {
        "method": c.method,
        "d_min": float(c.d_min),
        "weights": {
            "Q": float(w.Q),
            "R": [float(r) for r in w.R],
            "P": _auto_doc(w.P),
            "rate": [float(r) for r in w.rate],
        },
        "compatibility": _compatibility_doc(c.compatibility),
        "terminal": {"mode": t.mode, "gain": _auto_doc(t.gain), "radius": _auto_doc(t.radius)},
        "tube": c.tube,
        "initial_plan": c.initial_plan,
        "require_guarantees": bool(c.require_guarantees),
        "solve_budget": budget_doc(c.solve_budget),
        "model": c.model,
        "intersample": bool(c.intersample),
        "route": c.route,
        "schedule": c.schedule,
        "solver": {
            "name": s.name,
            "tol": float(s.tol),
            "max_iter": int(s.max_iter),
            "warm_start": bool(s.warm_start),
            "options": {str(k): _plain(v) for k, v in s.options},
        },
        "capf": {k: float(getattr(c.capf, k)) for k in ("k_a", "k_c", "k_r", "influence", "swirl")},
    }


def _scenario_document(s: Scenario) -> dict[str, Any]:
    return {
        "name": s.name,
        "description": s.description,
        "dt": float(s.dt),
        "horizon": int(s.horizon),
        "steps": int(s.steps),
        "seed": int(s.seed),
        "workspace": [float(x) for x in s.workspace],
        "disturbance": {"position": float(s.disturbance.position), "heading": float(s.disturbance.heading)},
        "robot": _robot_doc(s.robot),
        "agents": [
            {
                "id": a.id,
                "start": [float(x) for x in a.start],
                "goal": [float(x) for x in a.goal],
                **_robot_doc(a.robot),
            }
            for a in s.agents
        ],
        "obstacles": [{"id": o.id, "vertices": _points_doc(o.vertices)} for o in s.obstacles],
        "communication": _communication_doc(s.communication),
        "controller": _controller_doc(s.controller),
        "network": {
            "deadline": float(s.network.deadline),
            "first_deadline": float(s.network.first_deadline),
            "period": "lockstep" if s.network.period is None else float(s.network.period),
            "stop_steps": "never" if s.network.stop_steps is None else int(s.network.stop_steps),
            # only when not the default, so the fingerprints of every other scenario stay as they were
            **({"start": s.network.start} if s.network.start != "all" else {}),
        },
        "plant": {
            "integrator": s.plant.integrator,
            "draw": s.plant.draw,
            "scale": float(s.plant.scale),
            "jitter": float(s.plant.jitter),
        },
        "faults": {"fail": [format_failure(f) for f in s.faults.fail], "probability": float(s.faults.probability)},
    }
