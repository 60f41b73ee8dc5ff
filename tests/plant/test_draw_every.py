"""A plant for a controller faster than the disturbance period: the same draws per period, spread over it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drmpc.plant import Plant
from drmpc.run import at_rate
from drmpc.scenario import PlantSpec, load_scenario


@pytest.mark.parametrize("draw", ["uniform", "bound", "adversarial"])
def test_each_period_gets_one_draw_spread_over_its_steps(draw):
    sc = load_scenario("paper")
    sc = replace(sc, plant=replace(sc.plant, draw=draw))
    k, periods = 6, 5
    slow, fast = Plant(sc), Plant(at_rate(sc, k), draw_every=k)
    x = np.array([a.start_array for a in sc.agents], float)
    u = np.tile([0.5, 0.3], (sc.n_agents, 1))
    xs, xf = x.copy(), x.copy()
    applied = []
    for _ in range(periods):
        xs, ws = slow.step_all(xs, u)
        per = []
        for _ in range(k):
            xf, wf = fast.step_all(xf, u)
            per.append(wf)
        applied.append(per)
        # every step of the period adds w / k; together they add the period's draw
        np.testing.assert_allclose(np.sum(per, axis=0), np.asarray(fast.draws)[:, -1], rtol=0, atol=1e-15)
        for w in per:
            np.testing.assert_array_equal(w, per[0])
    draws_fast = np.asarray(fast.draws)
    assert draws_fast.shape == (sc.n_agents, periods, 3)
    if draw != "adversarial":  # state-independent: bit for bit the slow plant's sequence
        np.testing.assert_array_equal(draws_fast, np.asarray(slow.draws))
    else:  # on the boundary of W, one draw per period from the same stream
        np.testing.assert_allclose(np.hypot(draws_fast[..., 0], draws_fast[..., 1]), sc.disturbance.position)
        np.testing.assert_allclose(np.abs(draws_fast[..., 2]), sc.disturbance.heading)


def test_draw_every_one_is_the_old_plant():
    sc = load_scenario("crossing")
    a, b = Plant(sc), Plant(sc, draw_every=1)
    x = np.array([ag.start_array for ag in sc.agents], float)
    u = np.tile([0.4, -0.2], (sc.n_agents, 1))
    for _ in range(4):
        xa, wa = a.step_all(x, u)
        xb, wb = b.step_all(x, u)
        np.testing.assert_array_equal(xa, xb)
        np.testing.assert_array_equal(wa, wb)
        x = xa
    assert len(a.draws[0]) == 4


@pytest.mark.parametrize("bad", [0, 2.5, -1])
def test_draw_every_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match="draw_every"):
        Plant(load_scenario("paper"), draw_every=bad)


def test_at_rate_keeps_the_time_and_refuses_nonsense():
    sc = load_scenario("paper")
    fast = at_rate(sc, 6)
    assert fast.dt * 6 == pytest.approx(sc.dt) and fast.steps == sc.steps * 6
    assert at_rate(sc, 1) is sc
    assert isinstance(fast.plant, PlantSpec)
    with pytest.raises(ValueError, match="positive integer"):
        at_rate(sc, 0)
