"""The sections of a scenario document: one declarative table of :class:`~.fields.Field` rows per spec class.

Each ``_NAME`` below is a :class:`~.fields.Section`: the spec class it builds, its rows in the order of the
checks and, where they differ from the rows, the allowed keys in the order the messages list them. The few
values that are more than one field (the agents, obstacles, communication graph, compatibility bounds,
workspace, solver options, injected failures) have their own readers here. :func:`read_document` reads a whole
document; :func:`parse_failure` is the one reader other modules use directly.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from .budget import read_solve_budget
from .fields import (
    Field,
    Section,
    fail,
    found,
    join,
    read_choice,
    read_fields,
    read_footprint,
    read_identifier,
    read_list,
    read_mapping,
    read_number,
    read_polygon,
    read_section,
    read_vector,
    suggest,
    vertex_tuple,
)
from .spec import (
    DRAWS,
    INITIAL_PLANS,
    INTEGRATORS,
    METHODS,
    MODELS,
    ROUTES,
    SCHEDULES,
    TERMINAL_MODES,
    TUBES,
    AgentSpec,
    CapfSpec,
    CommunicationSpec,
    CompatibilitySpec,
    ControllerSpec,
    DisturbanceSpec,
    FaultSpec,
    NetworkSpec,
    ObstacleSpec,
    PlantSpec,
    RobotSpec,
    Scenario,
    SolverSpec,
    TerminalSpec,
    WeightsSpec,
)


def _ids(context: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(a.id for a in context["agents"])


# ---------------------------------------------------------------------------------------------------------
# readers of the values that are more than one field


def _workspace(value: object, path: str) -> tuple[float, float, float, float]:
    xmin, xmax, ymin, ymax = read_vector(value, path, 4, "[xmin, xmax, ymin, ymax] (4 numbers)")
    for lo, hi, axis in ((xmin, xmax, "x"), (ymin, ymax, "y")):
        if not lo < hi:
            fail(
                path,
                f"expected {axis}min < {axis}max, found {axis}min = {lo!r} and {axis}max = {hi!r}; "
                "the order is [xmin, xmax, ymin, ymax]",
            )
    return (xmin, xmax, ymin, ymax)


def _agents(value: object, path: str, context: Mapping[str, Any]) -> tuple[AgentSpec, ...]:
    """The agents, each with the scenario's ``robot`` changed by the robot keys it gives."""
    robot = context.get("robot", RobotSpec())
    example = "{id: a1, start: [x, y, theta], goal: [x, y]}"
    items = read_list(value, path, f"a non-empty list of agents {example}")
    if not items:
        fail(path, f"expected at least one agent, found an empty list; add an entry such as {example}")
    agents: list[AgentSpec] = []
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        p = f"{path}[{i}]"
        d = read_mapping(item, p, _AGENT_KEYS, required=("id", "start", "goal"), what=f"an agent {example}")
        aid = read_identifier(d["id"], f"{p}.id")
        if aid in first:
            fail(
                f"{p}.id",
                f"duplicate agent id {aid!r} (also {path}[{first[aid]}].id); give every agent its own id",
            )
        first[aid] = i
        start = read_vector(d["start"], f"{p}.start", 3, "[x, y, theta] (head point and heading in rad)")
        if abs(start[2]) > 2.0 * np.pi:  # a heading in degrees (90 for "facing +y") would be taken silently
            fail(f"{p}.start", f"heading {start[2]:g} is beyond +-2 pi: headings are in radians; if it is in degrees, "
                 f"write {math.remainder(math.radians(start[2]), 2.0 * math.pi):.4g} (rad)")  # fmt: skip
        goal = read_vector(d["goal"], f"{p}.goal", 2, "[x, y] (the head point's goal)")
        agents.append(
            AgentSpec(
                id=aid,
                start=(start[0], start[1], start[2]),
                goal=(goal[0], goal[1]),
                robot=replace(robot, **read_fields(_ROBOT.fields, d, p, context)),
            )
        )
    return tuple(agents)


def _obstacles(value: object, path: str) -> tuple[ObstacleSpec, ...]:
    items = read_list(value, path, "a list of obstacles {id: O1, vertices: [[x, y], ...]}")
    obstacles: list[ObstacleSpec] = []
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        p = f"{path}[{i}]"
        d = read_mapping(item, p, ("id", "vertices"), required=("vertices",), what="an obstacle {id, vertices}")
        if "id" in d:
            oid, how = read_identifier(d["id"], f"{p}.id"), ""
        else:
            oid, how = f"O{i + 1}", " (the default id of an obstacle without one)"
        if oid in first:
            fail(
                f"{p}.id",
                f"duplicate obstacle id {oid!r}{how} (also {path}[{first[oid]}]); give every obstacle its own id",
            )
        first[oid] = i
        obstacles.append(ObstacleSpec(id=oid, vertices=vertex_tuple(read_polygon(d["vertices"], f"{p}.vertices"))))
    return tuple(obstacles)


def _communication(value: object, path: str, context: Mapping[str, Any]) -> CommunicationSpec:
    ids = _ids(context)
    what = "'complete', {edges: [[id, id], ...]} or {radius: r}"
    if isinstance(value, str):
        if value == "complete":
            return CommunicationSpec(mode="complete")
        fail(path, f"expected {what}, found {found(value)}; {suggest(value, ('complete',))}")
    d = read_mapping(value, path, ("edges", "radius"), what=what)
    if len(d) != 1:
        fail(path, f"expected exactly one of 'edges' or 'radius', found {found(value)}; use {what}")
    if "radius" in d:
        return CommunicationSpec(mode="radius", radius=read_number(d["radius"], join(path, "radius"), gt=0.0))
    epath = join(path, "edges")
    edges: list[tuple[str, str]] = []
    seen: dict[frozenset[str], int] = {}
    for k, item in enumerate(read_list(d["edges"], epath, "a list of [id, id] pairs")):
        p = f"{epath}[{k}]"
        pair = read_list(item, p, "an [id, id] pair of agent ids")
        if len(pair) != 2:
            fail(p, f"expected an [id, id] pair of agent ids, found {found(pair)}")
        a, b = (read_identifier(x, f"{p}[{q}]") for q, x in enumerate(pair))
        for q, x in enumerate((a, b)):
            if x not in ids:
                fail(
                    f"{p}[{q}]",
                    f"unknown agent id {x!r}; {suggest(x, ids)}the agents are {', '.join(ids)}",
                )
        if a == b:
            fail(p, f"self-loop [{a}, {b}]: an edge joins two different agents; remove it")
        key = frozenset((a, b))
        if key in seen:
            fail(
                p,
                f"duplicate edge [{a}, {b}] (edges are undirected; same as {epath}[{seen[key]}]); remove it",
            )
        seen[key] = k
        edges.append((a, b))
    return CommunicationSpec(mode="edges", edges=tuple(edges))


def _compatibility(value: object, path: str) -> CompatibilitySpec:
    what = "'auto', {position: eps_p, heading: eps_theta} or {factor: f}"
    if isinstance(value, str):
        if value == "auto":
            return CompatibilitySpec()
        fail(path, f"expected {what}, found {found(value)}")
    d = read_mapping(value, path, ("position", "heading", "factor"), what=what)
    explicit = [k for k in ("position", "heading") if k in d]
    if "factor" in d:
        if explicit:
            fail(
                path,
                "give either explicit bounds {position, heading} or a {factor} for the automatic bounds, "
                f"not both; found the keys {', '.join(d)}",
            )
        return CompatibilitySpec(factor=read_number(d["factor"], join(path, "factor"), ge=1.0))
    if not explicit:
        fail(path, f"expected {what}, found an empty mapping")
    for key in ("position", "heading"):
        if key not in d:
            fail(join(path, key), "required key missing: explicit bounds need both 'position' and 'heading'")
    return CompatibilitySpec(
        position=read_number(d["position"], join(path, "position"), gt=0.0),
        heading=read_number(d["heading"], join(path, "heading"), gt=0.0),
    )


def _rate_weights(value: object, path: str) -> tuple[float, float]:
    what = "[r_dv, r_domega] (two numbers >= 0: the weights on the input changes from one step to the next)"
    items = read_list(value, path, what)
    if len(items) != 2:
        fail(path, f"expected {what}, found {found(items)}")
    r = tuple(
        read_number(v, f"{path}[{k}]", ge=0.0, hint="a rate weight is >= 0 (0: none)") for k, v in enumerate(items)
    )
    return (r[0], r[1])


def _solver_options(value: object, path: str) -> tuple[tuple[str, Any], ...]:
    if not isinstance(value, Mapping):
        fail(path, f"expected a mapping of solver options (name: value), found {found(value)}")
    items: list[tuple[str, Any]] = []
    for key, item in value.items():
        if not isinstance(key, str) or not key:
            fail(path, f"option names must be non-empty strings, found the key {found(key)}")
        p = join(path, key)
        if isinstance(item, (bool, np.bool_)):
            item = bool(item)
        elif isinstance(item, (int, np.integer)):
            item = int(item)
        elif isinstance(item, (float, np.floating)):
            item = read_number(item, p)
        elif isinstance(item, str):
            item = str(item)
        else:
            fail(
                p,
                f"expected a string, number or boolean (passed to the solver verbatim), found {found(item)}",
            )
        items.append((str(key), item))
    return tuple(sorted(items, key=lambda kv: kv[0]))


_FAIL_PATTERN = re.compile(r"\s*([A-Za-z0-9_.-]+)\s*@\s*([0-9]{1,9})\s*(?:-\s*([0-9]{1,9})\s*)?")
_FAIL_TEXT = "'ID@STEP' or 'ID@FIRST-LAST' (e.g. 'a1@3', 'a2@4-6'; steps count from 0)"


def parse_failure(value: object, path: str, ids: tuple[str, ...]) -> tuple[str, int, int]:
    """``'a2@4-6'`` -> ``('a2', 4, 6)``: an injected-failure range, with the agent id checked."""
    if not isinstance(value, str):
        fail(path, f"expected {_FAIL_TEXT}, found {found(value)}")
    m = _FAIL_PATTERN.fullmatch(value)
    if m is None:
        fail(path, f"expected {_FAIL_TEXT}, found {found(value)}")
    aid, lo = m.group(1), int(m.group(2))
    hi = int(m.group(3)) if m.group(3) is not None else lo
    if aid not in ids:
        fail(path, f"unknown agent id {aid!r}; {suggest(aid, ids)}the agents are {', '.join(ids)}")
    if hi < lo:
        fail(path, f"the range {lo}-{hi} is empty; write FIRST-LAST with FIRST <= LAST")
    return aid, lo, hi


def _failures(value: object, path: str, context: Mapping[str, Any]) -> tuple[tuple[str, int, int], ...]:
    ids = _ids(context)
    return tuple(
        parse_failure(x, f"{path}[{k}]", ids) for k, x in enumerate(read_list(value, path, f"a list of {_FAIL_TEXT}"))
    )


def _deadline_before_period(net: NetworkSpec, path: str) -> None:
    if net.period is not None and not net.deadline < net.period:
        fail(
            join(path, "deadline"),
            f"the deadline ({net.deadline:g} s) must be shorter than the period ({net.period:g} s), or the agents "
            "never have time to solve; lower the deadline or lengthen the period",
        )


# ---------------------------------------------------------------------------------------------------------
# the tables (rows in the order of the checks)

_ROBOT = Section(
    RobotSpec,
    (
        Field.number("offset", gt=0.0),
        Field.number("v_max", gt=0.0),
        Field.number("omega_max", gt=0.0),
        Field.value("footprint", read_footprint),
        Field.number(
            "a_max",
            gt=0.0,
            hint="an acceleration limit in m/s^2 must be positive; write 'none' for no limit",
            words=(("none", None),),
        ),
        Field.number(
            "alpha_max",
            gt=0.0,
            hint="an angular acceleration limit in rad/s^2 must be positive; write 'none' for no limit",
            words=(("none", None),),
        ),
    ),
    keys=("offset", "footprint", "v_max", "omega_max", "a_max", "alpha_max"),
)
_DISTURBANCE = Section(
    DisturbanceSpec,
    (Field.number("position", ge=0.0), Field.number("heading", ge=0.0)),
    document_order=True,
)
_PLANT = Section(
    PlantSpec,
    (
        Field.choice("integrator", INTEGRATORS, "integrator"),
        Field.choice("draw", DRAWS, "disturbance draw"),
        Field.number("scale", gt=0.0),
        Field.number(
            "jitter",
            ge=0.0,
            hint="the jitter is an angle in degrees >= 0",
            most=180.0,
            above="expected an angle in degrees in [0, 180], found {!r}; use at most 180",
        ),
    ),
)
_NETWORK = Section(
    NetworkSpec,
    (
        Field.number("deadline", gt=0.0, hint="a deadline in seconds must be positive"),
        Field.number("first_deadline", gt=0.0, hint="a deadline in seconds must be positive"),
        Field.number("period", gt=0.0, hint="seconds per step, or 'lockstep'", words=(("lockstep", None),)),
        Field.integer("stop_steps", ge=0, words=(("never", None),)),
        Field.choice("start", ("all", "partial"), "start rule"),
    ),
    check=_deadline_before_period,
)
_FAULTS = Section(
    FaultSpec,
    (
        Field("fail", _failures),
        Field.number(
            "probability",
            ge=0.0,
            hint="a probability is in [0, 1]",
            most=1.0,
            above="expected a probability in [0, 1], found {!r}; use at most 1",
        ),
    ),
)
_WEIGHTS = Section(
    WeightsSpec,
    (
        Field.number("Q", gt=0.0),
        Field.vector("R", 2, "[r_v, r_omega] (two numbers > 0)", gt=0.0),
        Field.auto_or_number("P", gt=0.0),
        Field.value("rate", _rate_weights),
    ),
)


def _terminal_mode(value: object, path: str) -> str:
    """``terminal.mode``: auto | strict | hold; the removed ``relaxed`` is refused with what to use instead."""
    if value == "relaxed":
        fail(
            path,
            "'relaxed' is no longer a terminal mode: it had no terminal constraint and no guarantee (robots drove "
            "into obstacles). Use 'hold' (goals at any distance, collision-free and recursively feasible) or "
            "'auto' (strict when its conditions pass, else hold)",
        )
    if isinstance(value, str) and value in TERMINAL_MODES:
        return value
    options = ", ".join(repr(c) for c in TERMINAL_MODES)
    fail(path, f"unknown terminal mode {found(value)}; {suggest(value, TERMINAL_MODES)}choose one of {options}")


_TERMINAL = Section(
    TerminalSpec,
    (
        Field.value("mode", _terminal_mode),
        Field.auto_or_number("gain", gt=0.0),
        Field.auto_or_number("radius", gt=0.0),
    ),
    what="'auto' or a mapping {mode, gain, radius}",
    word="auto",
)
_SOLVER = Section(
    SolverSpec,
    (
        Field.string("name"),
        Field.number("tol", gt=0.0),
        Field.integer("max_iter", ge=1),
        Field.boolean("warm_start"),
        Field.value("options", _solver_options),
    ),
)
_CAPF = Section(
    CapfSpec,
    (
        Field.number("k_a", gt=0.0, hint="the attraction gain must be positive"),
        Field.number("k_c", ge=0.0),
        Field.number("k_r", ge=0.0),
        Field.number("swirl", ge=0.0),
        Field.number("influence", gt=0.0),
    ),
    keys=("k_a", "k_c", "k_r", "influence", "swirl"),
)


def _route(value: object, path: str, context: object) -> str:
    """``controller.route``: auto, on or off (YAML 1.1 reads a bare on/off as a boolean: taken as meant)."""
    if isinstance(value, bool):
        return "on" if value else "off"
    return read_choice(value, path, ROUTES, "route mode")


def _schedule(value: object, path: str, context: object) -> str:
    """``controller.schedule``: auto, on or off (a bare on/off read as meant, as ``controller.route``)."""
    if isinstance(value, bool):
        return "on" if value else "off"
    return read_choice(value, path, SCHEDULES, "schedule mode")


_CONTROLLER = Section(
    ControllerSpec,
    (
        Field.choice("method", METHODS, "controller method"),
        Field.number("d_min", ge=0.0),
        Field.section("weights", _WEIGHTS),
        Field.value("compatibility", _compatibility),
        Field.section("terminal", _TERMINAL),
        Field.choice("tube", TUBES, "tube"),
        Field.choice("initial_plan", INITIAL_PLANS, "initial plan"),
        Field.boolean("require_guarantees"),
        Field("solve_budget", read_solve_budget),
        Field.choice("model", MODELS, "prediction model"),
        Field.boolean("intersample"),
        Field("route", _route),
        Field("schedule", _schedule),
        Field.section("solver", _SOLVER),
        Field.section("capf", _CAPF),
    ),
    what="a mapping of controller settings",
)
_SCENARIO = Section(
    Scenario,
    (
        Field.string("name"),
        Field.string("description", allow_empty=True),
        Field.number("dt", gt=0.0, hint="the sample time must be positive, e.g. 0.6"),
        Field.integer("horizon", ge=1),
        Field.integer("steps", ge=1),
        Field.integer("seed", ge=0),
        Field.value("workspace", _workspace),
        Field.section("disturbance", _DISTURBANCE),
        Field.section("robot", _ROBOT),
        Field("agents", _agents),
        Field.value("obstacles", _obstacles),
        Field("communication", _communication),
        Field.section("controller", _CONTROLLER),
        Field.section("plant", _PLANT),
        Field.section("network", _NETWORK),
        Field.section("faults", _FAULTS),
    ),
    what="a mapping (the scenario document)",
    required=("name", "agents"),
)

#: the allowed keys at the top level, of an agent and of ``controller``
_TOP_KEYS = _SCENARIO.allowed
_AGENT_KEYS = ("id", "start", "goal", *_ROBOT.allowed)
_CONTROLLER_KEYS = _CONTROLLER.allowed


def read_document(doc: object) -> Scenario:
    """Validate a plain document (parsed YAML or a user dict) into a Scenario; placement is not checked here. A
    ``disturbance`` number the document does not give is the default rate times its dt
    (:meth:`DisturbanceSpec.for_dt`)."""
    sc = read_section(_SCENARIO, doc, "")
    given = doc.get("disturbance") if isinstance(doc, Mapping) else None
    keys = set(given) if isinstance(given, Mapping) else set()
    if keys != {"position", "heading"}:
        rate = DisturbanceSpec.for_dt(sc.dt)
        sc = replace(
            sc,
            disturbance=DisturbanceSpec(
                position=sc.disturbance.position if "position" in keys else rate.position,
                heading=sc.disturbance.heading if "heading" in keys else rate.heading,
            ),
        )
    return sc
