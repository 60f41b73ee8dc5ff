"""ir-sim as the plant: its native differential drive, drmpc's footprints, obstacles and disturbances.

:class:`IrsimPlant` has :class:`~drmpc.plant.Plant`'s interface (``step_all``) but moves the robots with
ir-sim's own ``diff`` kinematics (forward Euler of the *axle midpoint* c at ir-sim's ``step_time``),
called ``substeps`` times per sampling period with the input held (zero-order hold). The conversions:

* state: drmpc's head point is ``p = c + ell (cos theta, sin theta)``; ir-sim's heading is wrapped to
  ``[-pi, pi]``, drmpc's is not, so the heading read back is unwrapped against the previous one,
  ``theta = theta_prev + wrap(theta_irsim - theta_prev)`` (one step turns by ``dt omega_max < pi``);
* footprint: drmpc's body polygon is in the head-point frame, ir-sim's in the axle frame: shifted by
  ``+ell`` along x;
* disturbance: ir-sim's own (Gaussian, velocity-proportional) noise is off. The same seeded w as
  :class:`Plant` (same streams, same draws) is added to the head-point state at every sampling step, and
  ir-sim's state is set to the disturbed pose;
* inputs: ir-sim clips commands to ``vel_min``/``vel_max`` (warning once, then silently). Its limits are set
  to the robot's ``+-v_max``/``+-omega_max`` and every input that ir-sim would clip is recorded in
  :attr:`IrsimPlant.clipped` (drmpc's inputs are within those bounds, so the list should stay empty);
* collisions: ``collision_mode: unobstructed`` (robots are not frozen at contact), and ir-sim's boolean
  collision flags are collected per robot after every substep and at the disturbed sampling-instant pose:
  :attr:`IrsimPlant.collisions` (steps x agents) and :attr:`IrsimPlant.collision_objects` (the names).

Headless: ir-sim is built with ``headless=True`` (no figure, no window, no keyboard or mouse), no animation
is saved and its logger only reports errors. ir-sim reads its world from a YAML file only; the file is
written to a temporary directory that is removed as soon as the environment is built.

With zero disturbance the next head point differs from the exact unicycle (:func:`drmpc.core.exact_np`)
only by ir-sim's Euler discretisation of the axle: :func:`euler_axle_error_bound` bounds it.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
from typing import Any

import numpy as np
import yaml

from ..errors import MissingExtra
from ..scenario import Scenario
from .plant import Plant


def import_irsim() -> Any:
    """The ``irsim`` module, or :class:`~drmpc.errors.MissingExtra` when the ``irsim`` extra is missing.

    Importing ir-sim tries to switch matplotlib to an interactive backend and prints each failure; its
    output is swallowed and the backend in use before the import is restored.
    """
    import matplotlib

    before = matplotlib.get_backend()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim
    except ImportError as exc:
        raise MissingExtra("irsim", "irsim", "the ir-sim plant") from exc
    finally:
        if matplotlib.get_backend() != before:
            matplotlib.use(before)
    return irsim


def wrap_angle(a: float) -> float:
    """``a`` wrapped to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def unwrap_heading(theta_prev: float, theta_wrapped: float) -> float:
    """The heading closest to ``theta_prev`` that equals ``theta_wrapped`` modulo 2 pi."""
    return theta_prev + wrap_angle(theta_wrapped - theta_prev)


def head_to_axle(xi: np.ndarray, ell: float) -> np.ndarray:
    """ir-sim's diff state (axle midpoint, heading) of the head-point state ``xi``."""
    return np.array([xi[0] - ell * math.cos(xi[2]), xi[1] - ell * math.sin(xi[2]), xi[2]])


def axle_to_head(c: np.ndarray, ell: float) -> np.ndarray:
    """The head-point state of ir-sim's diff state ``c`` (heading as ir-sim has it)."""
    return np.array([c[0] + ell * math.cos(c[2]), c[1] + ell * math.sin(c[2]), c[2]])


#: ir-sim's Euler integration may add at most this fraction of gamma_p per step (``substeps=None``)
SUBSTEP_SHARE = 0.5
MAX_SUBSTEPS = 200


def auto_substeps(scenario: Scenario) -> int:
    """The fewest substeps (10 .. MAX_SUBSTEPS) that keep ir-sim's integration error within SUBSTEP_SHARE of
    gamma_p for every robot (:func:`euler_axle_error_bound`), so the plant stays inside W as the guarantees
    assume; with gamma_p = 0 the largest count."""
    gp = float(scenario.disturbance.position) * SUBSTEP_SHARE
    worst = max(euler_axle_error_bound(a.robot.v_max, a.robot.omega_max, scenario.dt, 1) for a in scenario.agents)
    if gp <= 0:
        return MAX_SUBSTEPS
    return int(min(MAX_SUBSTEPS, max(10, np.ceil(worst / gp))))


def euler_axle_error_bound(v: float, omega: float, dt: float, substeps: int) -> float:
    """Bound on ``|p_irsim - p_exact|`` after one sampling step from the same state, no disturbance, with
    ``|u| <= (v, omega)``: ``v omega dt^2 / (2 substeps)``.

    Euler integrates the constant ``omega`` exactly, so both headings agree at every substep instant and the
    head-point error is the axle error, whatever ``ell``. Over one substep ``h = dt / substeps`` from heading
    ``th`` (complex notation, ``a = omega h``) the exact arc moves the axle by
    ``v h e^{i th} (e^{ia} - 1)/(ia)`` and Euler by ``v h e^{i th}``; the difference has modulus
    ``v h |int_0^1 (e^{ias} - 1) ds| <= v h int_0^1 |a| s ds = v h |a| / 2``. The ``substeps`` errors add at
    most up to ``substeps v h |a| / 2``. It is first order in ``h``: 2.7 cm for ``v = 1, omega = 1.5,
    dt = 0.6`` at 10 substeps, and 1e-6 m would take 27 000 substeps. The errors of the substeps point in
    directions turned by only ``a`` from one to the next, so the bound is nearly attained.
    """
    return v * omega * dt * dt / (2.0 * substeps)


def _world_doc(scenario: Scenario, step_time: float) -> dict[str, Any]:
    x0, x1, y0, y1 = scenario.workspace
    robots = []
    for a in scenario.agents:
        rb = a.robot
        ell = rb.offset
        robots.append(
            {
                "name": a.id,
                "kinematics": {"name": "diff", "noise": False},
                "shape": {"name": "polygon", "vertices": [[float(x) + ell, float(y)] for x, y in rb.footprint]},
                "state": [float(v) for v in head_to_axle(a.start_array, ell)],
                "vel_min": [-float(rb.v_max), -float(rb.omega_max)],
                "vel_max": [float(rb.v_max), float(rb.omega_max)],
                "goal": None,
            }
        )
    obstacles = [
        {
            "name": o.id,
            "kinematics": {"name": "static"},
            "shape": {"name": "polygon", "vertices": [[float(x), float(y)] for x, y in o.vertices]},
            "state": [0.0, 0.0, 0.0],
            "static": True,
        }
        for o in scenario.obstacles
    ]
    world = {
        "width": float(x1 - x0),
        "height": float(y1 - y0),
        "offset": [float(x0), float(y0)],
        "step_time": float(step_time),
        "sample_time": float(step_time),
        "collision_mode": "unobstructed",
        "control_mode": "auto",
    }
    doc: dict[str, Any] = {"world": world, "robot": robots}
    if obstacles:
        doc["obstacle"] = obstacles
    return doc


class IrsimPlant:
    """The robots as ir-sim's differential drives, with drmpc's disturbances: a drop-in for :class:`Plant`.

    ``substeps`` ir-sim steps of ``dt / substeps`` per sampling period, the input held. The disturbance
    streams are :class:`Plant`'s (:attr:`rngs`), so both plants draw the same w for the same scenario.
    """

    def __init__(self, scenario: Scenario, substeps: int | None = None, draw_every: int = 1) -> None:
        if substeps is None:
            substeps = auto_substeps(scenario)
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        irsim = import_irsim()
        self.scenario = scenario
        self.substeps = int(substeps)
        self.step_time = scenario.dt / self.substeps
        self.reference = Plant(scenario, draw_every=draw_every)  # draw_every: see Plant
        self.rngs = self.reference.rngs
        self.ells = self.reference.ells
        self.bodies = self.reference.bodies
        self.obstacles = self.reference.obstacles
        self.lower = np.array([[-a.robot.v_max, -a.robot.omega_max] for a in scenario.agents], dtype=float)
        self.upper = -self.lower
        with tempfile.TemporaryDirectory(prefix="drmpc-irsim-") as folder:
            path = os.path.join(folder, "world.yaml")
            with open(path, "w", encoding="utf-8") as fh:
                yaml.safe_dump(_world_doc(scenario, self.step_time), fh)
            with contextlib.redirect_stdout(io.StringIO()):
                self.env = irsim.make(path, headless=True, display=False, save_ani=False, log_level="ERROR")
        self.robots = list(self.env.robot_list)
        if [r.name for r in self.robots] != [a.id for a in scenario.agents]:
            raise RuntimeError("ir-sim did not keep the robots in the scenario's order")
        self.steps = 0
        self._collisions: list[np.ndarray] = []
        self.collision_objects: list[list[tuple[str, ...]]] = []
        self.clipped: list[dict[str, Any]] = []

    @property
    def collisions(self) -> np.ndarray:
        """``(steps, agents)`` bool: ir-sim flagged robot i in collision during sampling step t (after any
        substep, or at the disturbed pose reached at its end)."""
        A = len(self.robots)
        return np.array(self._collisions, dtype=bool).reshape(len(self._collisions), A)

    def set_states(self, states: np.ndarray) -> None:
        """Put every ir-sim robot at the head-point state ``states[i]`` (A, 3), heading wrapped as ir-sim keeps it."""
        for i, r in enumerate(self.robots):
            c = head_to_axle(np.asarray(states[i], float), self.ells[i])
            c[2] = wrap_angle(float(c[2]))
            r.set_state(c.reshape(3, 1))
        self.env.build_tree()

    def flags(self) -> tuple[np.ndarray, list[tuple[str, ...]]]:
        """ir-sim's collision check of every robot at the current poses: flags (A,) and the names hit."""
        for r in self.robots:
            r.check_collision_status()
        return (
            np.array([bool(r.collision) for r in self.robots]),
            [tuple(sorted(o.name for o in r.collision_obj)) for r in self.robots],
        )

    def _check_inputs(self, inputs: np.ndarray) -> None:
        applied = np.clip(inputs, self.lower, self.upper)
        for i in np.flatnonzero((applied != inputs).any(axis=1)):
            self.clipped.append(
                {
                    "step": self.steps,
                    "agent": self.scenario.agents[i].id,
                    "u": inputs[i].copy(),
                    "applied": applied[i].copy(),
                }
            )

    def _drive(self, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[set[str]]]:
        """Every robot one sampling period in ir-sim from ``states`` (A, 3) with ``inputs`` (A, 2) held: the
        undisturbed head-point states reached (headings unwrapped), the substeps' flags and names hit."""
        states = np.asarray(states, float)
        inputs = np.asarray(inputs, float)
        A = len(self.robots)
        if states.shape != (A, 3) or inputs.shape != (A, 2):
            raise ValueError(f"expected states ({A}, 3) and inputs ({A}, 2), got {states.shape} and {inputs.shape}")
        self._check_inputs(inputs)
        self.set_states(states)
        hit = np.zeros(A, dtype=bool)
        names: list[set[str]] = [set() for _ in range(A)]
        action = [inputs[i].reshape(2, 1) for i in range(A)]
        ids = [r.id for r in self.robots]
        for _ in range(self.substeps):
            self.env.step(action, action_id=ids)
            for i, r in enumerate(self.robots):
                if r.collision:
                    hit[i] = True
                    names[i].update(o.name for o in r.collision_obj)
        out = np.zeros((A, 3))
        for i, r in enumerate(self.robots):
            head = axle_to_head(np.asarray(r.state, float).reshape(-1)[:3], self.ells[i])
            head[2] = unwrap_heading(float(states[i, 2]), float(head[2]))
            out[i] = head
        return out, hit, names

    def step_all(self, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every robot one step: ``(next states (A, 3), disturbances (A, 3))``, like :meth:`Plant.step_all`."""
        nominal, hit, names = self._drive(states, inputs)
        A = len(self.robots)
        w = self.reference.disturbances(nominal)  # the same draws, from the same streams, as Plant
        nxt = nominal + w
        self.set_states(nxt)
        at_sample, at_names = self.flags()
        self._collisions.append(hit | at_sample)
        self.collision_objects.append([tuple(sorted(names[i] | set(at_names[i]))) for i in range(A)])
        self.steps += 1
        return nxt, w
