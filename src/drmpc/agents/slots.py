"""Slot planning: which obstacles and neighbours enter an agent's problem, at which stage and in which slot.

The choice is exact, not a heuristic. The compatibility constraint keeps the new plan within eps_p(k) of the
agent's own assumed trajectory at stage k, so its (un-grown) body lies in the disc of radius rho_i + eps_p(k)
around p_hat_i(k) (the *reach* of that stage; rho_i = the largest distance of a body vertex from the head
point). Under disc growth the row of stage k asks for a distance d_min + m_i(k) to an obstacle and
d_min + m_i(k) + s_j(k) to a neighbour's un-grown announced body, which lies in the disc of radius rho_j about
p_hat_j(k). An obstacle or neighbour whose disc keeps that distance from the reach (i.e. the disc of radius
rho_j + s_j(k) keeps d_min + m_i(k)) cannot constrain any feasible plan and is left out (:func:`relevance`).
The rest is packed into the smallest prebuilt slot count that fits (:data:`SLOT_SIZES`, :func:`slot_count`),
so the problem grows with the agents that matter, not with the team, and a key keeps its slot from one step
to the next where it can (:func:`assign`), so its warm start shifts with it.

Everything here is plain numpy on plans and polygons: no solver is needed to plan or to test the slots.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..core import Polytope
from ..exchange import AssumedPlan
from ..solve import SCALED_TOL

#: slot counts for which a solver is built (lazily, once per process): the smallest that fits is used
SLOT_SIZES: tuple[int, ...] = (0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)

#: what a slot holds: ("o", obstacle index) or ("a", agent index)
Key = tuple[str, int]

#: ``table[s][k-1]``: the key slot s holds at stage k (``None``: the slot is idle there)
SlotTable = list[list[Key | None]]

#: what an accepted plan may exceed its compatibility radius by (the acceptance check of drmpc.solve)
_CULL_TOL = SCALED_TOL


def slot_sizes(max_slots: int) -> list[int]:
    """The slot counts an agent with at most ``max_slots`` keys uses: the prebuilt ones below it, and itself."""
    return sorted({s for s in SLOT_SIZES if s < max_slots} | {max_slots})


def slot_count(rel: Mapping[Key, np.ndarray], sizes: Sequence[int], N: int) -> int:
    """The smallest of ``sizes`` that holds, at every stage, all keys relevant there."""
    need = max((sum(bool(m[k]) for m in rel.values()) for k in range(N)), default=0)
    return next(s for s in sizes if s >= need)


def assign(rel: Mapping[Key, np.ndarray], sizes: Sequence[int], N: int, prev: SlotTable) -> SlotTable:
    """Slot table ``table[s][k-1]`` for the relevance masks ``rel`` (key -> stages 1..N where it matters).

    Sticky: a key keeps the slot it had one stage later in the previous table ``prev``, so its warm start
    shifts with it; the other keys take the free slots in order."""
    S = slot_count(rel, sizes, N)
    table: SlotTable = [[None] * N for _ in range(S)]
    for k in range(N):
        keys = [key for key, m in rel.items() if m[k]]
        taken: set[int] = set()
        rest = []
        for key in keys:
            s = next((s for s in range(min(len(prev), S)) if k + 1 < N and prev[s][k + 1] == key), None)
            if s is not None and s not in taken:
                table[s][k] = key
                taken.add(s)
            else:
                rest.append(key)
        free = (s for s in range(S) if s not in taken)
        for key in rest:
            table[next(free)][k] = key
    return table


def slot_geometry(
    table: SlotTable,
    N: int,
    F: int,
    obs_A: np.ndarray,
    obs_b: np.ndarray,
    halfspaces: Callable[[int], tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sets the slots hold: ``slot_A (S, N, F, 2)``, ``slot_b (S, N, F)`` and ``active (S, N)``.

    Obstacle o is ``obs_A[o], obs_b[o]`` (padded to F faces); agent j's announced sets are ``halfspaces(j)``
    (``A (N, F, 2)``, ``b (N, F)`` for stages 1..N), asked for once per agent. Idle slots hold the empty
    constraint ``0 <= 1`` and are inactive."""
    S = len(table)
    slot_A = np.zeros((S, N, F, 2))
    slot_b = np.ones((S, N, F))
    active = np.zeros((S, N), bool)
    hs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for s, row in enumerate(table):
        for k0, key in enumerate(row):
            if key is None:
                continue
            kind, idx = key
            if kind == "o":
                slot_A[s, k0], slot_b[s, k0] = obs_A[idx], obs_b[idx]
            else:
                if idx not in hs:
                    hs[idx] = halfspaces(idx)
                slot_A[s, k0], slot_b[s, k0] = hs[idx][0][k0], hs[idx][1][k0]
            active[s, k0] = True
    return slot_A, slot_b, active


class SlotPlanner:
    """The slot planning of one agent: its obstacles, its neighbours' bodies and the reach of its stages.

    ``own_radii (N+1,)`` is the culling radius of the agent's own UN-GROWN body about its head point plus
    eps_p(k): rho_i + eps_p(k) (infinite where there is no compatibility bound: then nothing can be culled);
    ``own_margins (N+1,)`` its disc margins m_i(k), which the rows add to d_min (default 0). ``table`` is the
    table of the last step, the one the next :meth:`assign` keeps keys in.
    """

    def __init__(
        self,
        N: int,
        obstacles: Sequence[Polytope],
        bodies: Mapping[int, Polytope],
        own_radii: np.ndarray,
        d_min: float,
        own_margins: np.ndarray | None = None,
    ) -> None:
        self.N = N
        self.obstacles = list(obstacles)
        self.bodies = dict(bodies)  # neighbour index -> its robot-frame body, in the neighbours' order
        self.own_radii = np.asarray(own_radii, float)
        self.own_margins = np.zeros(N + 1) if own_margins is None else np.asarray(own_margins, float)
        self.d_min = d_min
        self.max_slots = len(self.obstacles) + len(self.bodies)
        self.sizes = slot_sizes(self.max_slots)
        self.table: SlotTable = []
        self._rho = {j: float(b.radius()) for j, b in self.bodies.items()}

    def neighbour_radii(self, j: int, margins: np.ndarray) -> np.ndarray:
        """Radii ``(N+1,)`` of the discs about p_hat_j(k) that hold neighbour j's announced set: rho_j + s_j(k)."""
        return self._rho[j] + np.asarray(margins, float)

    def relevance(self, Xhat: np.ndarray, plans: Mapping[int, AssumedPlan], exact: bool) -> dict[Key, np.ndarray]:
        """For every obstacle and every neighbour with a plan in ``plans`` (keyed by agent index): the stages
        k = 1..N (bool mask) where it can matter to a plan near the assumed trajectory ``Xhat (N+1, 3)``.

        A (key, stage) is dropped iff the reach disc keeps ``d_min + m_i(k)`` from the obstacle (a lower bound
        of the point-polygon distance) or ``d_min + m_i(k) + s_j(k)`` from the neighbour's body disc.
        ``exact = False`` keeps everything everywhere (no culling)."""
        N = self.N
        rel: dict[Key, np.ndarray] = {}
        P = Xhat[1:, :2]
        reach = self.own_radii[1:] + self.d_min + self.own_margins[1:] + _CULL_TOL
        for o, O in enumerate(self.obstacles):
            if exact:
                lb = np.max(P @ O.A.T - O.b[None, :], axis=1)  # lower bound of the point-polygon distance
                rel[("o", o)] = lb < reach
            else:
                rel[("o", o)] = np.ones(N, bool)
        for j in self.bodies:
            plan = plans.get(j)
            if plan is None:
                continue
            if exact:
                d = np.linalg.norm(P - plan.states[1:, :2], axis=1)
                rel[("a", j)] = d < reach + self.neighbour_radii(j, plan.margins)[1:]
            else:
                rel[("a", j)] = np.ones(N, bool)
        return rel

    def assign(self, rel: Mapping[Key, np.ndarray]) -> SlotTable:
        """:func:`assign` with this agent's slot counts, sticky to the last step's :attr:`table`."""
        return assign(rel, self.sizes, self.N, self.table)
