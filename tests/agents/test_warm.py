"""Warm starts without a solve: per-key memory shifted one stage, starting duals and multipliers for a new
slot table, and the round trip through plain trees and the no-pickle codec."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.agents import SlotMemory, WarmStart, warm_from_tree, warm_to_tree
from drmpc.exchange import INITIAL, decode_tree, encode_tree
from drmpc.solve import ROWS_PER_SLOT, LocalProblem, ProblemShape

N = 3


@pytest.fixture(scope="module")
def prob() -> LocalProblem:
    return LocalProblem(ProblemShape(N=N, body_faces=4, slots=2, faces=4))


def numbered(prob: LocalProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A primal vector and multipliers whose every entry is distinct (and nonzero)."""
    w = 1.0 + np.arange(prob.n_w, dtype=float)
    return w, -w, 1000.0 + np.arange(prob.n_g, dtype=float)


# agent 5 moves from slot 1 to slot 0 between stages; obstacle 0 is there at stages 1, 2 only
TABLE = [[("o", 0), ("o", 0), ("a", 5)], [("a", 5), ("a", 5), None]]


def test_remember_keeps_each_key_shifted_one_stage(prob):
    w, lx, lg = numbered(prob)
    _, _, D = prob.split_w(w)
    LXx, LXu, LXd = prob.split_w(lx)
    l0, base, LG, term = prob.split_lam_g(lg)
    warm = WarmStart()
    warm.remember(prob, TABLE, w, lx, lg)
    assert set(warm.mem) == {("o", 0), ("a", 5)}
    o, a = warm.mem[("o", 0)], warm.mem[("a", 5)]
    # stage k0 + 1 of this solve is stage k0 of the next: slot 0's obstacle at k0 = 1 lands at 0
    np.testing.assert_array_equal(o.D[0], D[1, 0])
    np.testing.assert_array_equal(o.LX[0], LXd[1, 0])
    np.testing.assert_array_equal(o.LG[0], LG[1, 0])
    assert not o.D[1:].any()  # nothing is known of the obstacle beyond
    # the agent, whichever slot held it: k0 = 1 (slot 1) lands at 0, k0 = 2 (slot 0) at 1 and, being the
    # last stage, also stays at 2
    np.testing.assert_array_equal(a.D, np.stack([D[1, 1], D[2, 0], D[2, 0]]))
    np.testing.assert_array_equal(a.LX, np.stack([LXd[1, 1], LXd[2, 0], LXd[2, 0]]))
    np.testing.assert_array_equal(a.LG, np.stack([LG[1, 1], LG[2, 0], LG[2, 0]]))
    # the shared rows shift too, the last stage repeated
    np.testing.assert_array_equal(warm.base_lx[0], np.vstack([LXx[:1], LXx[2:], LXx[-1:]]))
    np.testing.assert_array_equal(warm.base_lx[1], np.vstack([LXu[1:], LXu[-1:]]))
    np.testing.assert_array_equal(warm.base_lg[1], np.vstack([base[1:], base[-1:]]))
    np.testing.assert_array_equal(warm.base_lg[0], l0)
    np.testing.assert_array_equal(warm.base_lg[2], term)


def test_remember_without_shift_keeps_the_stages(prob):
    w, lx, lg = numbered(prob)
    _, _, D = prob.split_w(w)
    LXx, LXu, _ = prob.split_w(lx)
    warm = WarmStart()
    warm.remember(prob, TABLE, w, lx, lg, shift=False)
    np.testing.assert_array_equal(warm.mem[("a", 5)].D, np.stack([D[0, 1], D[1, 1], D[2, 0]]))
    np.testing.assert_array_equal(warm.mem[("o", 0)].D[:2], D[:2, 0])
    np.testing.assert_array_equal(warm.base_lx[0], LXx)
    np.testing.assert_array_equal(warm.base_lx[1], LXu)


def test_slot_starts_use_memory_where_known_and_the_guess_elsewhere(prob):
    sv = prob.shape.slot_vars
    known = SlotMemory(np.zeros((N, sv)), np.zeros((N, sv)), np.zeros((N, ROWS_PER_SLOT)))
    known.D[0], known.LX[0], known.LG[0] = 1.0, 2.0, 3.0  # stage 1 known, stages 2, 3 not (zero duals)
    warm = WarmStart({("a", 5): known})
    asked = []

    def guess(k0, key):
        asked.append((k0, key))
        return np.full(sv, 10.0 * (k0 + 1))

    table = [[("a", 5), ("a", 5), None], [("o", 0), None, ("a", 5)]]
    D, LX, LG = warm.slot_starts(prob, table, guess)
    assert D.shape == LX.shape == (N, 2, sv) and LG.shape == (N, 2, ROWS_PER_SLOT)
    assert asked == [(1, ("a", 5)), (0, ("o", 0)), (2, ("a", 5))]
    np.testing.assert_array_equal(D[0, 0], known.D[0])
    np.testing.assert_array_equal(LX[0, 0], known.LX[0])
    np.testing.assert_array_equal(LG[0, 0], known.LG[0])
    for k0, s in [(1, 0), (0, 1), (2, 1)]:  # guessed: duals from the guess, multipliers unknown
        assert (D[k0, s] == 10.0 * (k0 + 1)).all() and not LX[k0, s].any() and not LG[k0, s].any()
    assert not D[2, 0].any() and not D[1, 1].any()  # idle slots


def test_multipliers_only_when_the_shared_rows_are_known(prob):
    w, lx, lg = numbered(prob)
    full = [[("o", 0), ("o", 0), ("a", 5)], [("a", 5), ("a", 5), ("o", 0)]]  # no idle slot
    warm = WarmStart()
    D, LX, LG = warm.slot_starts(prob, full, lambda k0, key: np.zeros(prob.shape.slot_vars))
    assert warm.multipliers(prob, LX, LG) == (None, None)
    warm.remember(prob, full, w, lx, lg, shift=False)
    D, LX, LG = warm.slot_starts(prob, full, lambda k0, key: np.zeros(prob.shape.slot_vars))
    lam_x0, lam_g0 = warm.multipliers(prob, LX, LG)
    # without a shift and with the same table, the warm start is the solution's own multipliers
    np.testing.assert_array_equal(lam_x0, lx)
    np.testing.assert_array_equal(lam_g0, lg)
    np.testing.assert_array_equal(prob.join_w(*prob.unpack(w), D), w)
    warm.forget()
    assert warm.state() == {"mem": {}, "base_lx": None, "base_lg": None}


def test_warm_data_round_trip_through_a_message(prob):
    w, lx, lg = numbered(prob)
    warm = WarmStart()
    warm.remember(prob, TABLE, w, lx, lg)
    data = encode_tree(INITIAL, "0123456789abcdef", "a1", 0, {"warm": warm_to_tree(warm.state())})
    tree, _ = decode_tree(data, "0123456789abcdef", INITIAL)
    back = warm_from_tree(tree["warm"])
    assert list(back["mem"]) == list(warm.mem)
    for key, m in warm.mem.items():
        for name in ("D", "LX", "LG"):
            np.testing.assert_array_equal(getattr(back["mem"][key], name), getattr(m, name))
    for name in ("base_lx", "base_lg"):
        assert len(back[name]) == len(getattr(warm, name))
        for x, y in zip(back[name], getattr(warm, name), strict=True):
            np.testing.assert_array_equal(x, y)
    # an agent without warm-start data (stationary or sequential initial plan) sends and gets nothing
    assert warm_from_tree(warm_to_tree({})) == {"mem": {}, "base_lx": None, "base_lg": None}
