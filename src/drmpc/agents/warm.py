"""Warm starts of an agent's solves: what one solution leaves for the next, and how it travels.

A solution's dual variables and multipliers are kept per slot *key* (obstacle or neighbour), not per slot,
and shifted one stage: the slot a key holds changes as keys come and go, its values at stage k + 1 now are
its best guess for stage k at the next step. A key without memory at a stage starts from the exact duals
at the candidate pose (:func:`~drmpc.agents.guess.dual_guess`, supplied by the agent). The multipliers of
the rows every problem shares (initial state, dynamics, bounds, terminal) are kept alongside.

:func:`warm_to_tree` / :func:`warm_from_tree` turn the data into plain lists and arrays and back, so an
agent can be handed to another process through the no-pickle codec.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..solve import ROWS_PER_SLOT, LocalProblem
from .slots import Key, SlotTable


@dataclass
class SlotMemory:
    """Warm-start data of one slot key, stage-indexed for the next solve: duals and their multipliers."""

    D: np.ndarray  # (N, slot_vars)
    LX: np.ndarray  # (N, slot_vars)
    LG: np.ndarray  # (N, ROWS_PER_SLOT)


@dataclass
class WarmStart:
    """An agent's warm-start data: per-key memory and the multipliers of the shared rows."""

    mem: dict[Key, SlotMemory] = field(default_factory=dict)
    base_lx: tuple[np.ndarray, np.ndarray] | None = None  # (X part (N+1,3), U part (N,2))
    base_lg: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (init 3, base (N,5), term 1)

    def forget(self) -> None:
        """Drop everything (a failed solve's multipliers are no guide)."""
        self.mem, self.base_lx, self.base_lg = {}, None, None

    def state(self) -> dict[str, Any]:
        """The data as :meth:`Agent.initialise` takes it: ``{"mem", "base_lx", "base_lg"}``."""
        return {"mem": self.mem, "base_lx": self.base_lx, "base_lg": self.base_lg}

    def slot_starts(
        self,
        prob: LocalProblem,
        table: SlotTable,
        guess: Callable[[int, Key], np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Starting duals ``D``, their multipliers ``LX`` (both ``(N, S, slot_vars)``) and the slot rows'
        multipliers ``LG (N, S, ROWS_PER_SLOT)`` for the slot table: the key's memory where it has one,
        else ``guess(k0, key)`` for the duals (stage k0 + 1) and zero multipliers."""
        N, S = prob.shape.N, len(table)
        D = np.zeros((N, S, prob.shape.slot_vars))
        LX = np.zeros((N, S, prob.shape.slot_vars))
        LG = np.zeros((N, S, ROWS_PER_SLOT))
        for s, row in enumerate(table):
            for k0, key in enumerate(row):
                if key is None:
                    continue
                m = self.mem.get(key)
                if m is not None and np.any(m.D[k0]):
                    D[k0, s], LX[k0, s], LG[k0, s] = m.D[k0], m.LX[k0], m.LG[k0]
                else:
                    D[k0, s] = guess(k0, key)
        return D, LX, LG

    def multipliers(
        self, prob: LocalProblem, LX: np.ndarray, LG: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(lam_x0, lam_g0)`` of a solve with the slot multipliers ``LX``, ``LG``; ``None`` when the shared
        rows' multipliers are not known (then IPOPT starts them itself)."""
        if self.base_lx is None or self.base_lg is None:
            return None, None
        lam_x0 = prob.join_w(self.base_lx[0], self.base_lx[1], LX)
        l0, base, term = self.base_lg
        # the terminal row's and the rate block's multipliers carry over (the block has 2N + 2 rows in every
        # problem of the horizon); the hold rows are new every step (and their count may differ): they start at 0
        old = np.asarray(term, float)
        rest = np.zeros(prob.n_g - prob.terminal_row)
        rest[:1] = old[:1]
        rate = 2 * prob.shape.N + 2
        if len(old) >= 1 + rate:
            rest[-rate:] = old[-rate:]
        return lam_x0, prob.join_lam_g(l0, base, LG, rest)

    def remember(
        self,
        prob: LocalProblem,
        table: SlotTable,
        w: np.ndarray,
        lam_x: np.ndarray,
        lam_g: np.ndarray,
        *,
        shift: bool = True,
    ) -> None:
        """Keep a solution's duals and multipliers per key, shifted one stage for the next step
        (``shift=False``: as they are, for a solve whose stages the next one shares, the initial plan)."""
        N = prob.shape.N
        X, U, D = prob.split_w(w)
        LXx, LXu, LXd = prob.split_w(lam_x)
        l0, base, LGs, term = prob.split_lam_g(lam_g)
        mem: dict[Key, SlotMemory] = {}
        for s, row in enumerate(table):
            for k0, key in enumerate(row):
                if key is None:
                    continue
                m = mem.get(key)
                if m is None:
                    m = mem[key] = SlotMemory(
                        np.zeros((N, prob.shape.slot_vars)),
                        np.zeros((N, prob.shape.slot_vars)),
                        np.zeros((N, ROWS_PER_SLOT)),
                    )
                # stage k0+1 now is stage k0 at the next step; the last stage keeps its values
                if shift:
                    dsts = ([k0 - 1] if k0 > 0 else []) + ([k0] if k0 == N - 1 else [])
                else:
                    dsts = [k0]
                for dst in dsts:
                    m.D[dst], m.LX[dst], m.LG[dst] = D[k0, s], LXd[k0, s], LGs[k0, s]
        self.mem = mem
        if shift:
            vs = np.vstack
            self.base_lx = (vs([LXx[:1], LXx[2:], LXx[-1:]]), vs([LXu[1:], LXu[-1:]]))
            self.base_lg = (l0, vs([base[1:], base[-1:]]), term)
        else:
            self.base_lx, self.base_lg = (LXx, LXu), (l0, base, term)


def warm_to_tree(warm: dict[str, Any]) -> dict[str, Any]:
    """An agent's warm-start data (:meth:`Agent.warm_state`) as plain lists and arrays, for a message."""
    mem = warm.get("mem") or {}
    return {
        "mem": [{"kind": kind, "idx": int(idx), "D": m.D, "LX": m.LX, "LG": m.LG} for (kind, idx), m in mem.items()],
        "base_lx": list(warm["base_lx"]) if warm.get("base_lx") is not None else [],
        "base_lg": list(warm["base_lg"]) if warm.get("base_lg") is not None else [],
    }


def warm_from_tree(tree: dict[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`warm_to_tree`: the keyword arguments of :meth:`Agent.initialise`."""
    mem = {
        (str(e["kind"]), int(e["idx"])): SlotMemory(
            np.asarray(e["D"], float), np.asarray(e["LX"], float), np.asarray(e["LG"], float)
        )
        for e in tree.get("mem") or []
    }
    lx = tree.get("base_lx") or []
    lg = tree.get("base_lg") or []
    return {
        "mem": mem,
        "base_lx": tuple(np.asarray(a, float) for a in lx) if len(lx) == 2 else None,
        "base_lg": tuple(np.asarray(a, float) for a in lg) if len(lg) == 3 else None,
    }
