"""Scenarios: the validated, frozen description of a run.

The dataclasses below are the contract between the scenario file and every other module. A scenario is
built by :func:`load_scenario` from a built-in name, a YAML file or a dict; everything is checked before any
solve and every problem raises :class:`ScenarioError` naming the field path (``agents[2].goal``).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import os
import re
import reprlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import yaml

from ..core import Polytope, box, from_vertices, polygon_distance, signed_distance
from ..errors import GeometryError, ScenarioError

#: controller methods a scenario may name (``controller.method``); the last two are the baselines of §10
METHODS: tuple[str, ...] = ("robust", "nominal", "capf", "centralized")
#: error tubes (``controller.tube``): §3 componentwise bound (default) or the generic Lipschitz bound
TUBES: tuple[str, ...] = ("componentwise", "lipschitz")
#: how the t = 0 plan is found (``controller.initial_plan``), §9
INITIAL_PLANS: tuple[str, ...] = ("joint", "sequential", "stationary")
#: terminal modes (``controller.terminal.mode``), §7 and §9
TERMINAL_MODES: tuple[str, ...] = ("strict", "relaxed")
#: plant integrators (``plant.integrator``)
INTEGRATORS: tuple[str, ...] = ("euler", "rk4")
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
    the model mismatch then counts against W). ``draw``: ``uniform`` in W, ``bound`` (always on the
    boundary of W) or ``adversarial`` (on the boundary, pushing each robot toward its nearest obstacle,
    neighbour or wall, see :func:`drmpc.design.tube.adversarial_disturbance`). ``jitter`` [degrees] turns the
    adversarial push by a random angle in ``[-jitter, jitter]`` (seeded; 0: deterministic). ``scale``
    multiplies the bounds the plant draws from (``> 1`` means a disturbance larger than the controller
    assumes: the guarantees then do not hold and the report says so).
    """

    integrator: str = "euler"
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
    initial_plan: str = "joint"  # or "sequential", "stationary"
    require_guarantees: bool = True  # refuse to run when a §8 condition fails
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
    timeout); ``None`` (``never``): its reachable set keeps growing.
    """

    deadline: float = 0.5
    first_deadline: float = 10.0
    period: float | None = None
    stop_steps: int | None = 1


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
    network: NetworkSpec = field(default_factory=NetworkSpec)
    faults: FaultSpec = field(default_factory=FaultSpec)

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    @property
    def agent_ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.agents)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a plain document with every default filled in (what ``scenario.yaml`` holds).

        Only Python ``str``, ``int``, ``float``, ``bool``, ``list`` and ``dict`` appear, in the scenario-file
        schema, and ``load_scenario(s.to_dict()) == s``. Footprints are written as polygons and every agent
        lists its full robot parameters.
        """
        return _scenario_document(self)

    def fingerprint(self) -> str:
        """Short stable hash of the filled-in scenario (identifies a run's set-up across processes)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), default=float)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------------------------------------
# loading: sources (built-in name, file, dict) -> plain document -> validated Scenario

#: two goals closer than this [m] count as the same goal
GOAL_TOLERANCE = 1e-9

_PACKAGE = __name__.rpartition(".")[0] or "drmpc.scenario"
_ID_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
_ID_TEXT = "a string of letters, digits, '_', '.' and '-'"

_TOP_KEYS = (
    "name",
    "description",
    "dt",
    "horizon",
    "steps",
    "seed",
    "workspace",
    "disturbance",
    "robot",
    "agents",
    "obstacles",
    "communication",
    "controller",
    "plant",
    "network",
    "faults",
)
_ROBOT_KEYS = ("offset", "footprint", "v_max", "omega_max")
_AGENT_KEYS = ("id", "start", "goal", *_ROBOT_KEYS)
_CONTROLLER_KEYS = (
    "method",
    "d_min",
    "weights",
    "compatibility",
    "terminal",
    "tube",
    "initial_plan",
    "require_guarantees",
    "solver",
    "capf",
)

_repr = reprlib.Repr()
_repr.maxstring = 60
_repr.maxother = 60
_repr.maxlong = 40
_repr.maxlevel = 2
_repr.maxlist = _repr.maxtuple = 6
_repr.maxdict = 5


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and reads ``1e-6`` as a float (YAML 1.2), not a string."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge" or not isinstance(key_node, yaml.ScalarNode):
                    continue  # merge keys may override; non-scalar keys are refused by the base class
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping",
                        node.start_mark,
                        f"found the key {key!r} twice; remove one of them",
                        key_node.start_mark,
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _fail(path: str, message: str) -> NoReturn:
    raise ScenarioError(path, message)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _show(value: object) -> str:
    """A short repr of a user value (never raises, truncates long or deep values)."""
    try:
        return _repr.repr(value)
    except Exception:  # a huge int (str conversion limit) or an object with a broken __repr__
        return f"<{type(value).__name__}>"


def _kind(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, (int, np.integer)):
        return "an integer"
    if isinstance(value, (float, np.floating)):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (bytes, bytearray)):
        return "bytes"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"a {type(value).__name__}"


def _found(value: object) -> str:
    """``found ...`` text: the value and its YAML-level kind."""
    if value is None:
        return "null (nothing)"
    if isinstance(value, (bool, np.bool_)):
        return f"{'true' if value else 'false'} (a boolean)"
    if isinstance(value, (list, tuple)):
        n = len(value)
        return f"{_show(list(value))} (a list of {n} item{'' if n == 1 else 's'})"
    return f"{_show(value)} ({_kind(value)})"


def _suggest(word: object, choices: tuple[str, ...] | list[str]) -> str:
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    if not close:
        close = [c for c in choices if c.lower() == word.lower()]
    return f"did you mean {close[0]!r}? " if close else ""


def _mapping(
    value: object, path: str, allowed: tuple[str, ...], *, required: tuple[str, ...] = (), what: str = ""
) -> dict[str, Any]:
    """Check a mapping: string keys, no unknown keys (with a suggestion), the required keys present."""
    where = path or "the top level"
    if not isinstance(value, Mapping):
        _fail(path, f"expected {what or 'a mapping'}, found {_found(value)}")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if not isinstance(key, str):
            _fail(
                path,
                f"keys must be strings, found the key {_found(key)}; allowed keys at {where}: " + ", ".join(allowed),
            )
        if key not in allowed:
            _fail(
                _join(path, key),
                f"unknown key {key!r}; {_suggest(key, allowed)}allowed keys at {where}: {', '.join(allowed)}",
            )
        out[key] = item
    for key in required:
        if key not in out:
            _fail(_join(path, key), f"required key {key!r} is missing; add it to {where}")
    return out


def _number(value: object, path: str, *, gt: float | None = None, ge: float | None = None, hint: str = "") -> float:
    """A finite real number (bools refused), optionally bounded below."""
    bound = f" > {gt:g}" if gt is not None else f" >= {ge:g}" if ge is not None else ""
    expected = f"a finite number{bound}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        fix = "write a number (without quotes)"
        if isinstance(value, str):
            try:
                float(value)
                fix = "remove the quotes around the number"
            except ValueError:
                pass
        _fail(path, f"expected {expected}, found {_found(value)}; {fix}")
    try:
        x = float(value)
    except OverflowError:
        _fail(path, f"expected {expected}, found an integer too large for a float; use a smaller value")
    if not math.isfinite(x):
        _fail(path, f"expected {expected}, found {x!r} (not finite); replace it with a finite value")
    if (gt is not None and not x > gt) or (ge is not None and not x >= ge):
        _fail(path, f"expected {expected}, found {x!r}; " + (hint or f"use a value{bound}"))
    return x


def _integer(value: object, path: str, *, ge: int) -> int:
    """A whole number (bools and floats refused), at least ``ge``."""
    expected = f"an integer >= {ge}"
    if isinstance(value, (float, np.floating)):
        _fail(path, f"expected {expected}, found {_found(value)}; write a whole number without a decimal point")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        _fail(path, f"expected {expected}, found {_found(value)}; write a whole number (without quotes)")
    n = int(value)
    if n < ge:
        _fail(path, f"expected {expected}, found {_found(n)}; use a value >= {ge}")
    return n


def _boolean(value: object, path: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        _fail(path, f"expected true or false, found {_found(value)}")
    return bool(value)


def _string(value: object, path: str, *, allow_empty: bool = False) -> str:
    expected = "a string" if allow_empty else "a non-empty string"
    if not isinstance(value, str):
        _fail(path, f"expected {expected}, found {_found(value)}; quote it if YAML reads it as something else")
    if not allow_empty and not value.strip():
        _fail(path, f"expected {expected}, found {_found(value)}; write some text")
    return str(value)  # a plain str, also for str subclasses such as numpy.str_


def _identifier(value: object, path: str) -> str:
    if not isinstance(value, str):
        _fail(path, f"expected an id ({_ID_TEXT}), found {_found(value)}; quote it, e.g. id: 'a1'")
    if not _ID_PATTERN.fullmatch(value):
        _fail(
            path,
            f"expected an id ({_ID_TEXT}), found {_found(value)}; ids become network keys, so use only "
            "those characters (e.g. 'a1', 'robot_2')",
        )
    return str(value)


def _choice(value: object, path: str, choices: tuple[str, ...], what: str) -> str:
    if isinstance(value, str) and value in choices:
        return str(value)
    options = ", ".join(repr(c) for c in choices)
    _fail(path, f"unknown {what} {_found(value)}; {_suggest(value, choices)}choose one of {options}")


def _list(value: object, path: str, what: str) -> list[Any]:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        _fail(path, f"expected {what}, found {_found(value)}")
    return list(value)


def _vector(value: object, path: str, n: int, what: str, *, gt: float | None = None) -> tuple[float, ...]:
    items = _list(value, path, what)
    if len(items) != n:
        _fail(path, f"expected {what}, found {_found(items)}")
    return tuple(_number(v, f"{path}[{k}]", gt=gt) for k, v in enumerate(items))


def _auto_or_number(value: object, path: str, *, gt: float) -> float | None:
    if value == "auto" and isinstance(value, str):
        return None
    hint = "; " + _suggest(value, ("auto",)).strip() if _suggest(value, ("auto",)) else ""
    if (
        isinstance(value, str)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or isinstance(value, (bool, np.bool_))
    ):
        _fail(path, f"expected a finite number > {gt:g} or 'auto', found {_found(value)}{hint}")
    return _number(value, path, gt=gt)


def _geometry_message(exc: GeometryError, what: str) -> str:
    text = str(exc)
    return text[len(what) + 2 :] if text.startswith(f"{what}: ") else text


def _polygon(value: object, path: str) -> Polytope:
    items = _list(value, path, "a list of [x, y] vertices (at least 3)")
    if len(items) < 3:
        _fail(
            path,
            f"a polygon needs at least 3 vertices, found {_found(items)}; list its corners [[x, y], ...]",
        )
    points = [_vector(p, f"{path}[{k}]", 2, "an [x, y] pair of numbers") for k, p in enumerate(items)]
    try:
        with np.errstate(all="ignore"):
            return from_vertices(points, what="polygon")
    except GeometryError as exc:
        _fail(path, _geometry_message(exc, "polygon"))


def _vertex_tuple(poly: Polytope) -> tuple[tuple[float, float], ...]:
    return tuple((float(x), float(y)) for x, y in poly.vertices)


def _footprint(value: object, path: str) -> tuple[tuple[float, float], ...]:
    what = "{box: {length, width, center}} or {polygon: [[x, y], ...]}"
    d = _mapping(value, path, ("box", "polygon"), what=what)
    if len(d) != 1:
        _fail(path, f"expected exactly one of 'box' or 'polygon', found {_found(value)}; use {what}")
    if "polygon" in d:
        return _vertex_tuple(_polygon(d["polygon"], _join(path, "polygon")))
    bpath = _join(path, "box")
    b = _mapping(
        d["box"],
        bpath,
        ("length", "width", "center"),
        required=("length", "width"),
        what="a mapping {length, width, center}",
    )
    length = _number(b["length"], _join(bpath, "length"), gt=0.0)
    width = _number(b["width"], _join(bpath, "width"), gt=0.0)
    cx, cy = _vector(b.get("center", [0.0, 0.0]), _join(bpath, "center"), 2, "an [x, y] pair of numbers")
    try:
        with np.errstate(all="ignore"):
            poly = box(length, width, (cx, cy))
    except GeometryError as exc:
        _fail(bpath, _geometry_message(exc, "box"))
    return _vertex_tuple(poly)


def _robot_changes(d: dict[str, Any], path: str) -> dict[str, Any]:
    changes: dict[str, Any] = {}
    for key in ("offset", "v_max", "omega_max"):
        if key in d:
            changes[key] = _number(d[key], _join(path, key), gt=0.0)
    if "footprint" in d:
        changes["footprint"] = _footprint(d["footprint"], _join(path, "footprint"))
    return changes


def _disturbance(value: object, path: str) -> DisturbanceSpec:
    d = _mapping(value, path, ("position", "heading"), what="a mapping {position, heading}")
    return DisturbanceSpec(**{k: _number(v, _join(path, k), ge=0.0) for k, v in d.items()})


def _plant(value: object, path: str) -> PlantSpec:
    keys = ("integrator", "draw", "scale", "jitter")
    d = _mapping(value, path, keys, what="a mapping {integrator, draw, scale, jitter}")
    kw: dict[str, Any] = {}
    if "integrator" in d:
        kw["integrator"] = _choice(d["integrator"], _join(path, "integrator"), INTEGRATORS, "integrator")
    if "draw" in d:
        kw["draw"] = _choice(d["draw"], _join(path, "draw"), DRAWS, "disturbance draw")
    if "scale" in d:
        kw["scale"] = _number(d["scale"], _join(path, "scale"), gt=0.0)
    if "jitter" in d:
        jp = _join(path, "jitter")
        kw["jitter"] = _number(d["jitter"], jp, ge=0.0, hint="the jitter is an angle in degrees >= 0")
        if kw["jitter"] > 180.0:
            _fail(jp, f"expected an angle in degrees in [0, 180], found {kw['jitter']!r}; use at most 180")
    return PlantSpec(**kw)


def _network(value: object, path: str) -> NetworkSpec:
    keys = ("deadline", "first_deadline", "period", "stop_steps")
    d = _mapping(value, path, keys, what="a mapping {deadline, first_deadline, period, stop_steps}")
    kw: dict[str, Any] = {}
    for key in ("deadline", "first_deadline"):
        if key in d:
            kw[key] = _number(d[key], _join(path, key), gt=0.0, hint="a deadline in seconds must be positive")
    if "period" in d and d["period"] != "lockstep":
        kw["period"] = _number(d["period"], _join(path, "period"), gt=0.0, hint="seconds per step, or 'lockstep'")
    if "stop_steps" in d and d["stop_steps"] != "never":
        kw["stop_steps"] = _integer(d["stop_steps"], _join(path, "stop_steps"), ge=0)
    elif "stop_steps" in d:
        kw["stop_steps"] = None
    net = NetworkSpec(**kw)
    if net.period is not None and not net.deadline < net.period:
        _fail(
            _join(path, "deadline"),
            f"the deadline ({net.deadline:g} s) must be shorter than the period ({net.period:g} s), or the agents "
            "never have time to solve; lower the deadline or lengthen the period",
        )
    return net


_FAIL_PATTERN = re.compile(r"\s*([A-Za-z0-9_.-]+)\s*@\s*([0-9]{1,9})\s*(?:-\s*([0-9]{1,9})\s*)?")
_FAIL_TEXT = "'ID@STEP' or 'ID@FIRST-LAST' (e.g. 'a1@3', 'a2@4-6'; steps count from 0)"


def parse_failure(value: object, path: str, ids: tuple[str, ...]) -> tuple[str, int, int]:
    """``'a2@4-6'`` -> ``('a2', 4, 6)``: an injected-failure range, with the agent id checked."""
    if not isinstance(value, str):
        _fail(path, f"expected {_FAIL_TEXT}, found {_found(value)}")
    m = _FAIL_PATTERN.fullmatch(value)
    if m is None:
        _fail(path, f"expected {_FAIL_TEXT}, found {_found(value)}")
    aid, lo = m.group(1), int(m.group(2))
    hi = int(m.group(3)) if m.group(3) is not None else lo
    if aid not in ids:
        _fail(path, f"unknown agent id {aid!r}; {_suggest(aid, ids)}the agents are {', '.join(ids)}")
    if hi < lo:
        _fail(path, f"the range {lo}-{hi} is empty; write FIRST-LAST with FIRST <= LAST")
    return aid, lo, hi


def format_failure(item: tuple[str, int, int]) -> str:
    """``('a2', 4, 6)`` -> ``'a2@4-6'`` (the inverse of :func:`parse_failure`)."""
    aid, lo, hi = item
    return f"{aid}@{lo}" if lo == hi else f"{aid}@{lo}-{hi}"


def _faults(value: object, path: str, ids: tuple[str, ...]) -> FaultSpec:
    d = _mapping(value, path, ("fail", "probability"), what="a mapping {fail, probability}")
    kw: dict[str, Any] = {}
    if "fail" in d:
        fp = _join(path, "fail")
        kw["fail"] = tuple(
            parse_failure(x, f"{fp}[{k}]", ids) for k, x in enumerate(_list(d["fail"], fp, f"a list of {_FAIL_TEXT}"))
        )
    if "probability" in d:
        pp = _join(path, "probability")
        kw["probability"] = _number(d["probability"], pp, ge=0.0, hint="a probability is in [0, 1]")
        if kw["probability"] > 1.0:
            _fail(pp, f"expected a probability in [0, 1], found {kw['probability']!r}; use at most 1")
    return FaultSpec(**kw)


def _weights(value: object, path: str) -> WeightsSpec:
    d = _mapping(value, path, ("Q", "R", "P"), what="a mapping {Q, R, P}")
    kw: dict[str, Any] = {}
    if "Q" in d:
        kw["Q"] = _number(d["Q"], _join(path, "Q"), gt=0.0)
    if "R" in d:
        kw["R"] = _vector(d["R"], _join(path, "R"), 2, "[r_v, r_omega] (two numbers > 0)", gt=0.0)
    if "P" in d:
        kw["P"] = _auto_or_number(d["P"], _join(path, "P"), gt=0.0)
    return WeightsSpec(**kw)


def _compatibility(value: object, path: str) -> CompatibilitySpec:
    what = "'auto', {position: eps_p, heading: eps_theta} or {factor: f}"
    if isinstance(value, str):
        if value == "auto":
            return CompatibilitySpec()
        _fail(path, f"expected {what}, found {_found(value)}")
    d = _mapping(value, path, ("position", "heading", "factor"), what=what)
    explicit = [k for k in ("position", "heading") if k in d]
    if "factor" in d:
        if explicit:
            _fail(
                path,
                "give either explicit bounds {position, heading} or a {factor} for the automatic bounds, "
                f"not both; found the keys {', '.join(d)}",
            )
        return CompatibilitySpec(factor=_number(d["factor"], _join(path, "factor"), ge=1.0))
    if not explicit:
        _fail(path, f"expected {what}, found an empty mapping")
    for key in ("position", "heading"):
        if key not in d:
            _fail(_join(path, key), "required key missing: explicit bounds need both 'position' and 'heading'")
    return CompatibilitySpec(
        position=_number(d["position"], _join(path, "position"), gt=0.0),
        heading=_number(d["heading"], _join(path, "heading"), gt=0.0),
    )


def _terminal(value: object, path: str) -> TerminalSpec:
    what = "'auto' or a mapping {mode, gain, radius}"
    if isinstance(value, str):
        if value == "auto":
            return TerminalSpec()
        _fail(path, f"expected {what}, found {_found(value)}")
    d = _mapping(value, path, ("mode", "gain", "radius"), what=what)
    kw: dict[str, Any] = {}
    if "mode" in d:
        kw["mode"] = _choice(d["mode"], _join(path, "mode"), TERMINAL_MODES, "terminal mode")
    for key in ("gain", "radius"):
        if key in d:
            kw[key] = _auto_or_number(d[key], _join(path, key), gt=0.0)
    return TerminalSpec(**kw)


def _solver_options(value: object, path: str) -> tuple[tuple[str, Any], ...]:
    if not isinstance(value, Mapping):
        _fail(path, f"expected a mapping of solver options (name: value), found {_found(value)}")
    items: list[tuple[str, Any]] = []
    for key, item in value.items():
        if not isinstance(key, str) or not key:
            _fail(path, f"option names must be non-empty strings, found the key {_found(key)}")
        p = _join(path, key)
        if isinstance(item, (bool, np.bool_)):
            item = bool(item)
        elif isinstance(item, (int, np.integer)):
            item = int(item)
        elif isinstance(item, (float, np.floating)):
            item = _number(item, p)
        elif isinstance(item, str):
            item = str(item)
        else:
            _fail(
                p,
                f"expected a string, number or boolean (passed to the solver verbatim), found {_found(item)}",
            )
        items.append((str(key), item))
    return tuple(sorted(items, key=lambda kv: kv[0]))


def _solver(value: object, path: str) -> SolverSpec:
    d = _mapping(
        value,
        path,
        ("name", "tol", "max_iter", "warm_start", "options"),
        what="a mapping {name, tol, max_iter, warm_start, options}",
    )
    kw: dict[str, Any] = {}
    if "name" in d:
        kw["name"] = _string(d["name"], _join(path, "name"))
    if "tol" in d:
        kw["tol"] = _number(d["tol"], _join(path, "tol"), gt=0.0)
    if "max_iter" in d:
        kw["max_iter"] = _integer(d["max_iter"], _join(path, "max_iter"), ge=1)
    if "warm_start" in d:
        kw["warm_start"] = _boolean(d["warm_start"], _join(path, "warm_start"))
    if "options" in d:
        kw["options"] = _solver_options(d["options"], _join(path, "options"))
    return SolverSpec(**kw)


def _capf(value: object, path: str) -> CapfSpec:
    keys = ("k_a", "k_c", "k_r", "influence", "swirl")
    d = _mapping(value, path, keys, what="a mapping {k_a, k_c, k_r, influence, swirl}")
    kw: dict[str, Any] = {}
    if "k_a" in d:
        kw["k_a"] = _number(d["k_a"], _join(path, "k_a"), gt=0.0, hint="the attraction gain must be positive")
    for key in ("k_c", "k_r", "swirl"):
        if key in d:
            kw[key] = _number(d[key], _join(path, key), ge=0.0)
    if "influence" in d:
        kw["influence"] = _number(d["influence"], _join(path, "influence"), gt=0.0)
    return CapfSpec(**kw)


def _controller(value: object, path: str) -> ControllerSpec:
    d = _mapping(value, path, _CONTROLLER_KEYS, what="a mapping of controller settings")
    kw: dict[str, Any] = {}
    if "method" in d:
        kw["method"] = _choice(d["method"], _join(path, "method"), METHODS, "controller method")
    if "d_min" in d:
        kw["d_min"] = _number(d["d_min"], _join(path, "d_min"), ge=0.0)
    if "weights" in d:
        kw["weights"] = _weights(d["weights"], _join(path, "weights"))
    if "compatibility" in d:
        kw["compatibility"] = _compatibility(d["compatibility"], _join(path, "compatibility"))
    if "terminal" in d:
        kw["terminal"] = _terminal(d["terminal"], _join(path, "terminal"))
    if "tube" in d:
        kw["tube"] = _choice(d["tube"], _join(path, "tube"), TUBES, "tube")
    if "initial_plan" in d:
        kw["initial_plan"] = _choice(d["initial_plan"], _join(path, "initial_plan"), INITIAL_PLANS, "initial plan")
    if "require_guarantees" in d:
        kw["require_guarantees"] = _boolean(d["require_guarantees"], _join(path, "require_guarantees"))
    if "solver" in d:
        kw["solver"] = _solver(d["solver"], _join(path, "solver"))
    if "capf" in d:
        kw["capf"] = _capf(d["capf"], _join(path, "capf"))
    return ControllerSpec(**kw)


def _workspace(value: object, path: str) -> tuple[float, float, float, float]:
    xmin, xmax, ymin, ymax = _vector(value, path, 4, "[xmin, xmax, ymin, ymax] (4 numbers)")
    for lo, hi, axis in ((xmin, xmax, "x"), (ymin, ymax, "y")):
        if not lo < hi:
            _fail(
                path,
                f"expected {axis}min < {axis}max, found {axis}min = {lo!r} and {axis}max = {hi!r}; "
                "the order is [xmin, xmax, ymin, ymax]",
            )
    return (xmin, xmax, ymin, ymax)


def _agents(value: object, path: str, robot: RobotSpec) -> tuple[AgentSpec, ...]:
    example = "{id: a1, start: [x, y, theta], goal: [x, y]}"
    items = _list(value, path, f"a non-empty list of agents {example}")
    if not items:
        _fail(path, f"expected at least one agent, found an empty list; add an entry such as {example}")
    agents: list[AgentSpec] = []
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        p = f"{path}[{i}]"
        d = _mapping(item, p, _AGENT_KEYS, required=("id", "start", "goal"), what=f"an agent {example}")
        aid = _identifier(d["id"], f"{p}.id")
        if aid in first:
            _fail(
                f"{p}.id",
                f"duplicate agent id {aid!r} (also {path}[{first[aid]}].id); give every agent its own id",
            )
        first[aid] = i
        start = _vector(d["start"], f"{p}.start", 3, "[x, y, theta] (head point and heading in rad)")
        goal = _vector(d["goal"], f"{p}.goal", 2, "[x, y] (the head point's goal)")
        agents.append(
            AgentSpec(
                id=aid,
                start=(start[0], start[1], start[2]),
                goal=(goal[0], goal[1]),
                robot=replace(robot, **_robot_changes(d, p)),
            )
        )
    return tuple(agents)


def _obstacles(value: object, path: str) -> tuple[ObstacleSpec, ...]:
    items = _list(value, path, "a list of obstacles {id: O1, vertices: [[x, y], ...]}")
    obstacles: list[ObstacleSpec] = []
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        p = f"{path}[{i}]"
        d = _mapping(item, p, ("id", "vertices"), required=("vertices",), what="an obstacle {id, vertices}")
        if "id" in d:
            oid, how = _identifier(d["id"], f"{p}.id"), ""
        else:
            oid, how = f"O{i + 1}", " (the default id of an obstacle without one)"
        if oid in first:
            _fail(
                f"{p}.id",
                f"duplicate obstacle id {oid!r}{how} (also {path}[{first[oid]}]); give every obstacle its own id",
            )
        first[oid] = i
        obstacles.append(ObstacleSpec(id=oid, vertices=_vertex_tuple(_polygon(d["vertices"], f"{p}.vertices"))))
    return tuple(obstacles)


def _communication(value: object, path: str, ids: tuple[str, ...]) -> CommunicationSpec:
    what = "'complete', {edges: [[id, id], ...]} or {radius: r}"
    if isinstance(value, str):
        if value == "complete":
            return CommunicationSpec(mode="complete")
        _fail(path, f"expected {what}, found {_found(value)}; {_suggest(value, ('complete',))}")
    d = _mapping(value, path, ("edges", "radius"), what=what)
    if len(d) != 1:
        _fail(path, f"expected exactly one of 'edges' or 'radius', found {_found(value)}; use {what}")
    if "radius" in d:
        return CommunicationSpec(mode="radius", radius=_number(d["radius"], _join(path, "radius"), gt=0.0))
    epath = _join(path, "edges")
    edges: list[tuple[str, str]] = []
    seen: dict[frozenset[str], int] = {}
    for k, item in enumerate(_list(d["edges"], epath, "a list of [id, id] pairs")):
        p = f"{epath}[{k}]"
        pair = _list(item, p, "an [id, id] pair of agent ids")
        if len(pair) != 2:
            _fail(p, f"expected an [id, id] pair of agent ids, found {_found(pair)}")
        a, b = (_identifier(x, f"{p}[{q}]") for q, x in enumerate(pair))
        for q, x in enumerate((a, b)):
            if x not in ids:
                _fail(
                    f"{p}[{q}]",
                    f"unknown agent id {x!r}; {_suggest(x, ids)}the agents are {', '.join(ids)}",
                )
        if a == b:
            _fail(p, f"self-loop [{a}, {b}]: an edge joins two different agents; remove it")
        key = frozenset((a, b))
        if key in seen:
            _fail(
                p,
                f"duplicate edge [{a}, {b}] (edges are undirected; same as {epath}[{seen[key]}]); remove it",
            )
        seen[key] = k
        edges.append((a, b))
    return CommunicationSpec(mode="edges", edges=tuple(edges))


def _fmt_box(ws: tuple[float, float, float, float]) -> str:
    return f"[{ws[0]:g}, {ws[1]:g}] x [{ws[2]:g}, {ws[3]:g}]"


def _check_placement(
    agents: tuple[AgentSpec, ...], obstacles: tuple[ObstacleSpec, ...], ws: tuple[float, float, float, float]
) -> None:
    """Starts and goals inside the workspace, clear of obstacles and of each other."""

    def inside(x: float, y: float) -> bool:
        return ws[0] <= x <= ws[1] and ws[2] <= y <= ws[3]

    for i, a in enumerate(agents):
        for key, point in (("start", a.start[:2]), ("goal", a.goal)):
            if not inside(*point):
                _fail(
                    f"agents[{i}].{key}",
                    f"{a.start if key == 'start' else a.goal} is outside the workspace {_fmt_box(ws)}; "
                    f"move the {key} inside or enlarge 'workspace'",
                )
    with np.errstate(all="ignore"):
        obstacle_sets = [o.polytope for o in obstacles]
        bodies = [a.body.transform(np.array(a.start[:2]), a.start[2]) for a in agents]
        for i, (a, body) in enumerate(zip(agents, bodies, strict=True)):
            for m, (o, poly) in enumerate(zip(obstacles, obstacle_sets, strict=True)):
                if polygon_distance(body, poly) <= 0.0:
                    depth = -signed_distance(body, poly)
                    verb = f"overlaps obstacle {o.id!r} by {depth:.3g} m" if depth > 0 else f"touches obstacle {o.id!r}"
                    how = f"{verb} (obstacles[{m}])"
                    _fail(
                        f"agents[{i}].start",
                        f"the body of agent {a.id!r} at its start pose {a.start} {how}; move the start or "
                        "the obstacle so that the body is clear",
                    )
                if poly.contains(np.array(a.goal)):
                    _fail(
                        f"agents[{i}].goal",
                        f"{a.goal} lies inside obstacle {o.id!r} (obstacles[{m}]); move the goal out of it",
                    )
        for j in range(len(agents)):
            for i in range(j):
                if polygon_distance(bodies[i], bodies[j]) <= 0.0:
                    _fail(
                        f"agents[{j}].start",
                        f"the body of agent {agents[j].id!r} at its start pose {agents[j].start} overlaps "
                        f"the body of agent {agents[i].id!r} (agents[{i}]) at {agents[i].start}; move one "
                        "of the starts apart",
                    )
                gi, gj = agents[i].goal, agents[j].goal
                if math.hypot(gi[0] - gj[0], gi[1] - gj[1]) <= GOAL_TOLERANCE:
                    _fail(
                        f"agents[{j}].goal",
                        f"{gj} is also the goal of agent {agents[i].id!r} (agents[{i}]); two robots cannot "
                        "both end there, give each agent its own goal",
                    )


def _build(doc: object) -> Scenario:
    """Validate a plain document (already parsed YAML or a user dict) into a Scenario."""
    d = _mapping(doc, "", _TOP_KEYS, required=("name", "agents"), what="a mapping (the scenario document)")
    kw: dict[str, Any] = {"name": _string(d["name"], "name")}
    if "description" in d:
        kw["description"] = _string(d["description"], "description", allow_empty=True)
    if "dt" in d:
        kw["dt"] = _number(d["dt"], "dt", gt=0.0, hint="the sample time must be positive, e.g. 0.6")
    if "horizon" in d:
        kw["horizon"] = _integer(d["horizon"], "horizon", ge=1)
    if "steps" in d:
        kw["steps"] = _integer(d["steps"], "steps", ge=1)
    if "seed" in d:
        kw["seed"] = _integer(d["seed"], "seed", ge=0)
    if "workspace" in d:
        kw["workspace"] = _workspace(d["workspace"], "workspace")
    if "disturbance" in d:
        kw["disturbance"] = _disturbance(d["disturbance"], "disturbance")
    robot = RobotSpec()
    if "robot" in d:
        robot_doc = _mapping(d["robot"], "robot", _ROBOT_KEYS, what="a mapping {offset, footprint, v_max, omega_max}")
        robot = replace(robot, **_robot_changes(robot_doc, "robot"))
    kw["robot"] = robot
    agents = _agents(d["agents"], "agents", robot)
    kw["agents"] = agents
    if "obstacles" in d:
        kw["obstacles"] = _obstacles(d["obstacles"], "obstacles")
    if "communication" in d:
        kw["communication"] = _communication(d["communication"], "communication", tuple(a.id for a in agents))
    if "controller" in d:
        kw["controller"] = _controller(d["controller"], "controller")
    if "plant" in d:
        kw["plant"] = _plant(d["plant"], "plant")
    if "network" in d:
        kw["network"] = _network(d["network"], "network")
    if "faults" in d:
        kw["faults"] = _faults(d["faults"], "faults", tuple(a.id for a in agents))
    scenario = Scenario(**kw)
    _check_placement(scenario.agents, scenario.obstacles, scenario.workspace)
    return scenario


def _parse_yaml(text: str, origin: str) -> object:
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        detail = "; ".join(x for x in (exc.context, exc.problem) if x) or "syntax error"
        _fail("", f"{origin}: invalid YAML{where}: {detail}; fix the syntax there")
    except Exception as exc:  # the YAML library's own failures (bad !!int, deep nesting ...)
        _fail("", f"{origin}: invalid YAML: {type(exc).__name__}: {_show(str(exc))}")


def _load_text(text: str, origin: str) -> Scenario:
    doc = _parse_yaml(text, origin)
    if doc is None:
        _fail("", f"{origin}: the document is empty; a scenario needs at least 'name' and 'agents'")
    try:
        return _build(doc)
    except ScenarioError as exc:
        raise ScenarioError(exc.path, f"{exc.message} [in {origin}]") from None


def _load_file(path: Path) -> Scenario:
    known = ", ".join(sorted(_builtin_files())) or "none"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        _fail("", f"scenario file not found: {str(path)!r}; check the path, or use a built-in name ({known})")
    except IsADirectoryError:
        _fail("", f"{str(path)!r} is a directory; expected a YAML scenario file")
    except UnicodeDecodeError as exc:
        _fail("", f"{str(path)!r} is not UTF-8 text ({exc.reason} at byte {exc.start}); save it as UTF-8 YAML")
    except (OSError, ValueError) as exc:
        _fail("", f"cannot read the scenario file {str(path)!r}: {exc}")
    return _load_text(text, str(path))


def _builtin_files() -> dict[str, Traversable]:
    """Built-in scenario files by name (file stem), sorted."""
    try:
        folder = resources.files(_PACKAGE).joinpath("builtin")
        entries = [e for e in folder.iterdir() if e.name.endswith(".yaml") and e.is_file()]
    except (OSError, ImportError, TypeError, ValueError):
        return {}
    return {e.name[: -len(".yaml")]: e for e in sorted(entries, key=lambda e: e.name)}


def _load_builtin(name: str, entry: Traversable) -> Scenario:
    origin = f"built-in scenario {name!r}"
    try:
        text = entry.read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:
        _fail("", f"cannot read the {origin}: {exc}")
    return _load_text(text, origin)


def _load_string(text: str) -> Scenario:
    files = _builtin_files()
    if text in files:
        return _load_builtin(text, files[text])
    looks_like_path = any(sep in text for sep in ("/", "\\", os.sep)) or text.endswith((".yaml", ".yml"))
    if not looks_like_path:
        try:
            is_file = Path(text).is_file()
        except (OSError, ValueError):
            is_file = False
        if not is_file:
            names = tuple(files)
            _fail(
                "",
                f"unknown built-in scenario {text!r}; {_suggest(text, names)}the built-in scenarios are "
                f"{', '.join(names) or 'none'}; or give a path to a YAML file (ending in .yaml)",
            )
    return _load_file(Path(text))


def load_scenario(source: object) -> Scenario:
    """Load and validate a scenario.

    ``source`` is a built-in scenario name (see :func:`builtin_scenarios`), a path (``str`` or
    :class:`pathlib.Path`) to a YAML file, or a mapping in the scenario-file schema. A string that names a
    built-in scenario is loaded as that scenario even if a file of the same name exists; any other string
    is a path. Every problem raises :class:`ScenarioError` naming the offending field; nothing else escapes.
    """
    expected = "a built-in scenario name, a path to a YAML file (str or pathlib.Path) or a dict"
    if isinstance(source, Mapping):
        return _build(source)
    if isinstance(source, str):
        return _load_string(source)
    if isinstance(source, os.PathLike):
        try:
            fs_path = os.fspath(source)
        except (TypeError, ValueError) as exc:
            _fail("", f"expected {expected}, found a path-like object that fails: {exc}")
        if isinstance(fs_path, str):
            return _load_file(Path(fs_path))
        source = fs_path
    if isinstance(source, (bytes, bytearray)):
        _fail(
            "",
            f"expected {expected}, found bytes; decode them to a str path, or parse the YAML and pass the dict",
        )
    _fail("", f"expected {expected}, found {_found(source)}")


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names mapped to their one-line descriptions (the first line of ``description``)."""
    out: dict[str, str] = {}
    for name, entry in _builtin_files().items():
        description = ""
        try:
            doc = yaml.load(entry.read_text(encoding="utf-8"), Loader=_StrictLoader)  # noqa: S506
        except Exception:  # a broken built-in file is reported by load_scenario, not here
            doc = None
        if isinstance(doc, Mapping) and isinstance(doc.get("description"), str):
            lines = doc["description"].strip().splitlines()
            description = lines[0].strip() if lines else ""
        out[name] = description
    return out


# ---------------------------------------------------------------------------------------------------------
# writing: Scenario -> plain document (the inverse of _build)


def _plain(value: Any) -> Any:
    """Python scalar for a (possibly numpy) scalar option value."""
    return value.item() if isinstance(value, np.generic) else value


def _points_doc(vertices: tuple[tuple[float, float], ...]) -> list[list[float]]:
    return [[float(x), float(y)] for x, y in vertices]


def _auto_doc(value: float | None) -> float | str:
    return "auto" if value is None else float(value)


def _robot_doc(robot: RobotSpec) -> dict[str, Any]:
    return {
        "offset": float(robot.offset),
        "footprint": {"polygon": _points_doc(robot.footprint)},
        "v_max": float(robot.v_max),
        "omega_max": float(robot.omega_max),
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
        "weights": {"Q": float(w.Q), "R": [float(r) for r in w.R], "P": _auto_doc(w.P)},
        "compatibility": _compatibility_doc(c.compatibility),
        "terminal": {"mode": t.mode, "gain": _auto_doc(t.gain), "radius": _auto_doc(t.radius)},
        "tube": c.tube,
        "initial_plan": c.initial_plan,
        "require_guarantees": bool(c.require_guarantees),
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
        },
        "plant": {
            "integrator": s.plant.integrator,
            "draw": s.plant.draw,
            "scale": float(s.plant.scale),
            "jitter": float(s.plant.jitter),
        },
        "faults": {"fail": [format_failure(f) for f in s.faults.fail], "probability": float(s.faults.probability)},
    }
