"""Scenarios: the validated, frozen description of a run.

The dataclasses below are the contract between the scenario file and every other module. A scenario is
built by :func:`load_scenario` from a built-in name, a YAML file or a dict; everything is checked before any
solve and every problem raises :class:`ScenarioError` naming the field path (``agents[2].goal``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import Polytope, from_vertices

__all__ = [
    "ScenarioError",
    "RobotSpec",
    "AgentSpec",
    "ObstacleSpec",
    "DisturbanceSpec",
    "PlantSpec",
    "CommunicationSpec",
    "WeightsSpec",
    "CompatibilitySpec",
    "TerminalSpec",
    "SolverSpec",
    "ControllerSpec",
    "Scenario",
    "METHODS",
    "load_scenario",
    "builtin_scenarios",
]

#: controller methods a scenario may name (``controller.method``)
METHODS: tuple[str, ...] = ("robust", "nominal")


class ScenarioError(ValueError):
    """An invalid scenario. ``path`` is the offending field (``agents[2].goal``), or ``""`` for the root."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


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


@dataclass(frozen=True, kw_only=True)
class DisturbanceSpec:
    """The bounded set W = {w : ||w_p|| <= position, |w_theta| <= heading} (per step)."""

    position: float = 0.005
    heading: float = 0.002


@dataclass(frozen=True, kw_only=True)
class PlantSpec:
    """How the simulated plant moves.

    ``integrator``: ``euler`` (the nominal model plus w) or ``rk4`` (exact unicycle under zero-order hold;
    the model mismatch then counts against W). ``draw``: ``uniform`` in W or ``bound`` (always on the
    boundary of W). ``scale`` multiplies the bounds the plant draws from (``> 1`` means a disturbance larger
    than the controller assumes: the guarantees then do not hold and the report says so).
    """

    integrator: str = "euler"
    draw: str = "uniform"
    scale: float = 1.0


@dataclass(frozen=True, kw_only=True)
class CommunicationSpec:
    """``complete`` graph, an explicit undirected ``edges`` list, or every pair within ``radius``."""

    mode: str = "complete"
    edges: tuple[tuple[str, str], ...] = ()
    radius: float | None = None


@dataclass(frozen=True, kw_only=True)
class WeightsSpec:
    """Stage cost q ||p - p_r||^2 + r_v v^2 + r_w w^2; terminal cost p_f ||p - p_r||^2 (``P=None``: auto)."""

    Q: float = 1.0
    R: tuple[float, float] = (0.1, 0.1)
    P: float | None = None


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

    ``mode``: ``strict`` (terminal constraint, guarantees) or ``relaxed`` (terminal cost only).
    """

    mode: str = "strict"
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
class ControllerSpec:
    method: str = "robust"
    d_min: float = 0.05
    weights: WeightsSpec = field(default_factory=WeightsSpec)
    compatibility: CompatibilitySpec = field(default_factory=CompatibilitySpec)
    terminal: TerminalSpec = field(default_factory=TerminalSpec)
    tube: str = "componentwise"  # or "lipschitz"
    initial_plan: str = "joint"  # or "sequential", "stationary"
    require_guarantees: bool = True  # refuse to run when a §8 condition fails
    solver: SolverSpec = field(default_factory=SolverSpec)


@dataclass(frozen=True, kw_only=True)
class Scenario:
    name: str
    description: str = ""
    dt: float = 0.6
    horizon: int = 12
    steps: int = 40
    seed: int = 0
    workspace: tuple[float, float, float, float] = (-10.0, 10.0, -10.0, 10.0)
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    robot: RobotSpec = field(default_factory=RobotSpec)
    agents: tuple[AgentSpec, ...] = ()
    obstacles: tuple[ObstacleSpec, ...] = ()
    communication: CommunicationSpec = field(default_factory=CommunicationSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    @property
    def agent_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.agents)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain document with every default filled in (what ``scenario.yaml`` holds)."""
        raise NotImplementedError  # filled in with the loader

    def fingerprint(self) -> str:
        """Short stable hash of the filled-in scenario (identifies a run's set-up across processes)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), default=float)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_scenario(source: object) -> Scenario:
    """Load a scenario from a built-in name, a path to a YAML file, or a dict. Raises ScenarioError."""
    raise NotImplementedError


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names mapped to their one-line descriptions."""
    raise NotImplementedError
