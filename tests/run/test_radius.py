"""``communication: {radius: r}`` in the closed loop: per-step coupling from the announced positions
(drmpc.design.coupled), what an uncoupled pair does not see, and a run with a radius condition 7 accepts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from drmpc.design import derive_params, radius_check
from drmpc.report import summarize
from drmpc.run import DistributedTeam, run
from drmpc.scenario import CommunicationSpec, load_scenario

#: two pairs far apart, each crossing in its own region (dt = 0.2 s, N = 8: condition 7 needs about 4.96 m)
CLUSTERS = {
    "name": "clusters",
    "dt": 0.2,
    "horizon": 8,
    "steps": 30,
    "workspace": [-9.0, 9.0, -4.0, 4.0],
    "disturbance": {"position": 0.0016667, "heading": 0.00066667},
    "agents": [
        {"id": "w1", "start": [-6.0, -0.9, 1.5708], "goal": [-6.0, 0.6]},
        {"id": "w2", "start": [-4.5, 0.9, -1.5708], "goal": [-4.5, -0.6]},
        {"id": "e1", "start": [4.5, -0.9, 1.5708], "goal": [4.5, 0.6]},
        {"id": "e2", "start": [6.0, 0.9, -1.5708], "goal": [6.0, -0.6]},
    ],
}


def clusters(radius=None, **over):
    doc = {**CLUSTERS, **over}
    if radius is not None:
        doc["communication"] = {"radius": radius}
    return load_scenario(doc)


def test_radius_0_01_and_the_complete_graph_now_differ():
    base = replace(load_scenario("crossing"), steps=14)
    tiny = replace(base, communication=CommunicationSpec(mode="radius", radius=0.01))
    a, b = run(base), run(tiny, force=True)
    assert np.max(np.abs(a.states - b.states)) > 1e-3  # the pairs that meet in the middle no longer see each other
    assert b.meta["communication"]["coupled"] == [0] * 14 and b.meta["communication"]["pairs"] == 6
    assert "communication" not in a.meta


def test_a_pair_out_of_range_is_not_coupled():
    sc = clusters(5.0)
    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    per = team.neighbour_plans(team.announced(0))
    assert set(per[0]) == {"w1", "w2"} and set(per[2]) == {"e1", "e2"}
    res = team.step(0, np.array([a.start_array for a in sc.agents]))
    assert all(r.status == "ok" for r in res)
    # w1's problem holds no slot for e1 or e2 at any stage (indices 2, 3), only for w2 if any
    keys = {key for row in team.agents[0].table for key in row if key is not None}
    assert not keys & {("a", 2), ("a", 3)}
    team.close()
    # the complete graph gives w1 every plan
    full = DistributedTeam(clusters())
    assert set(full.neighbour_plans(full.announced(0))[0]) == {"w1", "w2", "e1", "e2"}


def test_a_run_with_a_radius_condition_7_accepts_is_safe_in_continuous_time():
    need = radius_check(clusters(1.0), derive_params(clusters(1.0))[0]).worst.need
    sc = clusters(round(need + 0.05, 2))
    _, report = derive_params(sc)
    assert report.all_pass  # no --force
    log = run(sc)
    m = summarize(log)
    assert m["verdict"] == "safe" and m["fallbacks"] == 0
    ev = m["safety_events"]["continuous"]
    assert ev["collisions"] == 0 and ev["d_min_violations"] == 0
    coupled = log.meta["communication"]["coupled"]
    assert len(coupled) == sc.steps and max(coupled) == 2  # only the pairs within a cluster
