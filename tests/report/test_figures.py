"""What the figures show (issue #13): the binding pairs, readable scenes, separable inputs, a real-time GIF.

Tests look at the figure objects (line labels, limits, legend placement, artists), never at pixels.
"""

from __future__ import annotations

from dataclasses import replace

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import StepPatch  # noqa: E402
from PIL import Image  # noqa: E402

from drmpc import load_scenario, run  # noqa: E402
from drmpc.core import point_polygon_distance
from drmpc.report import metrics, plots  # noqa: E402
from synthetic_logs import box_robot, four_agent_log, make_log, square, stationary  # noqa: E402


def _labels(ax) -> list[str]:
    return [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def _pair_labels(ax) -> list[str]:
    """Labels of the drawn distance series (lines with more than one point that are not horizontal rules)."""
    return [ln.get_label() for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


def _hlines(ax) -> dict[str, float]:
    out = {}
    for ln in ax.get_lines():
        y = np.asarray(ln.get_ydata(), float)
        if len(y) == 2 and y[0] == y[1] and list(ln.get_xdata()) == [0, 1]:
            out[ln.get_label()] = float(y[0])
    return out


def _rendered(fig):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


@pytest.fixture(scope="module")
def five():
    """Five parked unit boxes on the x axis at known gaps: r1-r2 0.5 m, r2-r3 1.0 m, r3-r4 2.0 m, r4-r5 0.2 m
    (the other pairs 2.5 m and more); one obstacle 0.3 m above r3 and one 1.5 m below r5."""
    xs = [0.0, 1.5, 3.5, 6.5, 7.7]
    X = stationary([(x, 0.0, 0.0) for x in xs], 6)
    obstacles = [square(3.5, 1.3, 1.0), square(7.7, -2.5, 1.0)]  # body top 0.5 -> gap 0.3; bottom -0.5 -> 1.5
    return make_log(X, obstacles=obstacles, workspace=(-2.0, 10.0, -4.0, 3.0), d_min=0.1)


@pytest.fixture(scope="module")
def paper_short():
    """One real run: paper's first ten steps hold its binding pair (a4 / O1 or a2 / O2, at step 4)."""
    return run(replace(load_scenario("paper"), steps=10))


# --- Fig. 4 -----------------------------------------------------------------------------------------------


def test_fig4_draws_the_k_closest_agent_pairs_closest_first(five):
    fig = plots.plot_agent_distances(five)
    full, zoom = fig.axes
    assert _pair_labels(full) == ["r4-r5", "r1-r2", "r2-r3", "r3-r4"]  # gaps 0.2, 0.5, 1.0, 2.0 of 10 pairs
    assert _pair_labels(zoom) == _pair_labels(full)
    D = metrics.pairwise_distances(five)
    assert np.allclose(full.get_lines()[0].get_ydata(), D[:, 3, 4])
    assert "the 4 closest of 10" in full.get_title()


def test_fig4_draws_all_pairs_when_few_and_restricts_to_an_agent(five):
    three = make_log(stationary([(0, 0, 0), (2, 0, 0), (5, 0, 0)], 3))
    assert sorted(_pair_labels(plots.plot_agent_distances(three).axes[0])) == ["r1-r2", "r1-r3", "r2-r3"]
    labels = _pair_labels(plots.plot_agent_distances(five, agent="r3").axes[0])
    assert labels == ["r2-r3", "r3-r4", "r1-r3", "r3-r5"]  # r3's four pairs, closest first
    assert len(_pair_labels(plots.plot_agent_distances(five, k=2).axes[0])) == 2


def test_fig4_has_d_min_on_both_panels_and_a_zoom_where_it_is_visible(five):
    fig = plots.plot_agent_distances(five)
    full, zoom = fig.axes
    for ax in (full, zoom):
        lines = _hlines(ax)
        dmin = [v for k, v in lines.items() if "d_{min}" in k]
        assert dmin == [pytest.approx(0.1)]
        assert ax.get_ylabel() == "body distance [m]"
        assert "centre" not in " ".join(lines)  # no head-point "safe centre distance" line any more
    assert zoom.get_xlabel() == "time [s]"
    lo, hi = zoom.get_ylim()
    assert lo <= 0.0 < 0.1 < 0.2 < hi  # contact, d_min and the closest pair (0.2 m) all inside the zoom
    assert 0.05 < (0.1 - lo) / (hi - lo) < 0.6  # d_min is not squashed against an axis
    assert full.get_ylim()[1] >= 0.2 and full.get_ylim()[1] - full.get_ylim()[0] > hi - lo
    assert "r4-r5 0.2000 m" in zoom.get_title()


def test_fig4_legend_outside_the_axes(five):
    fig = plots.plot_agent_distances(five)
    r = _rendered(fig)
    full = fig.axes[0]
    assert full.get_legend().get_window_extent(r).x0 >= full.get_window_extent(r).x1


def test_fig4_single_agent_says_so():
    fig = plots.plot_agent_distances(make_log(stationary([(0, 0, 0)], 2)))
    assert any("no pairs" in t.get_text() for ax in fig.axes for t in ax.texts)


# --- Fig. 5 -----------------------------------------------------------------------------------------------


def test_fig5_draws_the_closest_agent_obstacle_pairs(five):
    fig = plots.plot_obstacle_distances(five)
    full, zoom = fig.axes
    labels = _pair_labels(full)
    assert len(labels) == 4 and "of 10" in full.get_title()
    assert labels[:2] == ["r3/o1", "r2/o1"]  # 0.3 m straight below o1, then r2 diagonally
    O = metrics.obstacle_distances(five)  # noqa: E741
    mins = sorted(O.min(axis=0).ravel())
    assert [float(np.min(ln.get_ydata())) for ln in full.get_lines()[:4]] == pytest.approx(mins[:4])
    assert any("d_{min}" in k for k in _hlines(zoom))
    assert full.get_ylabel() == zoom.get_ylabel() == "body distance [m]"


def test_fig5_filters_by_agent_and_obstacle(five):
    assert _pair_labels(plots.plot_obstacle_distances(five, agent="r5", obstacle="o2").axes[0]) == ["r5/o2"]
    assert _pair_labels(plots.plot_obstacle_distances(five, obstacle=1).axes[0])[0] == "r5/o2"


def test_fig5_without_obstacles_says_so():
    fig = plots.plot_obstacle_distances(make_log(stationary([(0, 0, 0), (3, 0, 0)], 2)))
    assert any("no obstacles" in t.get_text() for ax in fig.axes for t in ax.texts)


def test_paper_binding_pairs_appear(paper_short):
    O = metrics.obstacle_distances(paper_short)  # noqa: E741
    D = metrics.pairwise_distances(paper_short)
    fig5 = plots.plot_obstacle_distances(paper_short)
    t, i, m = np.unravel_index(np.argmin(O), O.shape)
    pair = (paper_short.agent_ids[i], paper_short.scenario.obstacles[m].id)
    # paper is mirror-symmetric: a4 passes O1 as a2 passes O2, so the binding pair is one of the two
    assert pair in {("a4", "O1"), ("a2", "O2")}
    assert _pair_labels(fig5.axes[0])[0] == f"{pair[0]}/{pair[1]}"
    # the figure draws the pairs closest first: the order of their minima over the run
    order = sorted(
        (float(O[:, a, o].min()), f"{paper_short.agent_ids[a]}/{paper_short.scenario.obstacles[o].id}")
        for a in range(O.shape[1])
        for o in range(O.shape[2])
    )
    drawn = _pair_labels(fig5.axes[0])
    assert drawn == [label for _, label in order[: len(drawn)]]
    marker = next(ln for ln in fig5.axes[1].get_lines() if ln.get_label() == "closest")
    assert float(marker.get_ydata()[0]) == pytest.approx(float(O.min()))
    assert float(marker.get_xdata()[0]) == pytest.approx(t * paper_short.dt)
    lo, hi = fig5.axes[1].get_ylim()
    assert lo < metrics.d_min(paper_short) < float(O.min()) < hi
    fig4 = plots.plot_agent_distances(paper_short)
    t, i, j = np.unravel_index(np.argmin(D), D.shape)
    ids = sorted((paper_short.agent_ids[i], paper_short.agent_ids[j]))
    assert _pair_labels(fig4.axes[0])[0] == f"{ids[0]}-{ids[1]}"
    assert plots.FIGURES["fig4_centre_distances"] is plots.plot_agent_distances
    assert plots.FIGURES["fig5_vertex_distances"] is plots.plot_obstacle_distances


# --- Fig. 3 -----------------------------------------------------------------------------------------------


def test_fig3_covers_the_whole_workspace_with_its_aspect(five):
    fig = plots.plot_trajectories(five)
    ax = fig.axes[0]
    x0, x1, y0, y1 = five.scenario.workspace
    assert ax.get_xlim()[0] < x0 and ax.get_xlim()[1] > x1
    assert ax.get_ylim()[0] < y0 and ax.get_ylim()[1] > y1
    assert ax.get_aspect() == 1.0
    wide = make_log(stationary([(0, 0, 0)], 2), workspace=(-8.0, 8.0, -2.0, 2.0))
    tall = make_log(stationary([(0, 0, 0)], 2), workspace=(-2.0, 2.0, -8.0, 8.0))
    (ww, wh), (tw, th) = (plots.plot_trajectories(g).get_size_inches() for g in (wide, tall))
    assert ww / wh > 1.5 and tw / th < 0.8
    for g in (wide, tall):  # the axes fill most of the figure: no large empty margins
        fig = plots.plot_trajectories(g)
        r = _rendered(fig)
        box, fb = fig.axes[0].get_window_extent(r), fig.bbox
        assert box.width / fb.width > 0.4 and box.height / fb.height > 0.4
        assert box.width / box.height == pytest.approx(
            np.diff(fig.axes[0].get_xlim())[0] / np.diff(fig.axes[0].get_ylim())[0], rel=0.02
        )


def test_fig3_legend_outside_with_start_goal_and_terminal_sets():
    log = four_agent_log(steps=8)
    fig = plots.plot_trajectories(log)
    ax = fig.axes[0]
    r = _rendered(fig)
    leg = ax.get_legend()
    assert leg.get_window_extent(r).x0 >= ax.get_window_extent(r).x1
    texts = [t.get_text() for t in leg.get_texts()]
    assert texts[:4] == ["r1", "r2", "r3", "r4"]
    assert {"start", "goal", "obstacle"} <= set(texts)
    assert any(t.startswith("terminal set") for t in texts)


def test_fig3_goal_is_hollow_on_top_of_a_different_start_marker():
    log = four_agent_log(steps=8)
    ax = plots.plot_trajectories(log).axes[0]
    singles = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 1]
    starts = [ln for ln in singles if ln.get_marker() == "o"]
    goals = [ln for ln in singles if ln.get_marker() == "*"]
    assert len(starts) == len(goals) == log.scenario.n_agents
    for s, g in zip(starts, goals, strict=True):
        assert g.get_markerfacecolor() == "none" and s.get_markerfacecolor() != "none"
        assert g.get_zorder() > s.get_zorder()
    for i, g in enumerate(goals):
        assert (g.get_xdata()[0], g.get_ydata()[0]) == pytest.approx(log.scenario.agents[i].goal)


def test_fig3_time_labels_on_the_drawn_bodies():
    log = four_agent_log(steps=8)
    ax = plots.plot_trajectories(log, body_every=4).axes[0]
    bodies = [p for p in ax.patches if type(p).__name__ == "Polygon" and p.get_alpha() == pytest.approx(0.18)]
    times = [t for t in ax.texts if t.get_text().startswith("t = ")]
    assert len(times) == len(bodies) == 3 * log.scenario.n_agents  # instants 0, 4, 8 of every agent
    assert sorted({t.get_text() for t in times}) == ["t = 0 s", "t = 2.4 s", "t = 4.8 s"]
    for t, b in zip(times, bodies, strict=True):  # each label sits at the top of its body
        V = b.get_xy()
        assert t.get_position() == pytest.approx((V[:-1, 0].mean(), V[:, 1].max()))


def test_fig3_parked_bodies_are_not_stacked():
    X = stationary([(0.0, 0.0, 0.0)], 10)
    X[0, :3, 0] = [-3.0, -1.5, 0.0]  # arrives at step 2, then parked for 8 steps
    ax = plots.plot_trajectories(make_log(X), body_every=1).axes[0]
    assert sorted(t.get_text() for t in ax.texts if t.get_text().startswith("t = ")) == [
        "t = 0 s",
        "t = 0.5 s",
        "t = 1 s",
    ]


def test_fig3_obstacle_labels_inside_when_they_fit_else_next_to_the_polygon():
    X = stationary([(0.0, 0.0, 0.0)], 2)
    log = make_log(X, obstacles=[square(3.0, 3.0, 3.0), square(-3.0, -3.0, 0.05)], workspace=(-5, 5, -5, 5))
    ax = plots.plot_trajectories(log).axes[0]
    (big, small) = (o.polytope for o in log.scenario.obstacles)
    label = {t.get_text(): t for t in ax.texts if t.get_text() in ("o1", "o2")}
    assert big.contains(np.array(label["o1"].get_position()))
    pos = np.array(label["o2"].get_position())
    assert not small.contains(pos)
    assert np.linalg.norm(pos - small.centroid) < 0.3 and label["o2"].get_va() == "bottom"


# --- Fig. 6 -----------------------------------------------------------------------------------------------


def test_fig6_line_styles_differ_per_agent():
    log = four_agent_log(steps=8)
    fig = plots.plot_inputs(log)
    for ax in fig.axes:
        steps = [p for p in ax.patches if isinstance(p, StepPatch)]
        assert [p.get_label() for p in steps] == list(log.agent_ids)
        styles = [p.get_linestyle() for p in steps]
        assert len({str(s) for s in styles}) == len(steps)
        assert len({tuple(np.round(p.get_edgecolor(), 6)) for p in steps}) == len(steps)
    r = _rendered(fig)
    assert fig.axes[0].get_legend().get_window_extent(r).x0 >= fig.axes[0].get_window_extent(r).x1


# --- animation --------------------------------------------------------------------------------------------


def _parks_at(step: int, steps: int = 12, jitter: float = 0.004) -> object:
    """Two agents that move 0.5 m per step until ``step``, then stay within ``jitter`` of where they are."""
    X = stationary([(0.0, 0.0, 0.0), (0.0, 3.0, 0.0)], steps)
    X[:, : step + 1, 0] = np.linspace(-0.5 * step, 0.0, step + 1)
    X[:, step + 1 :, 0] += jitter * (-1.0) ** np.arange(steps - step)
    return make_log(X, robots=[box_robot(0.5)] * 2, dt=0.5)


def test_rest_instant_ignores_jitter_but_not_motion():
    assert plots.rest_instant(_parks_at(4)) == 4
    assert plots.rest_instant(_parks_at(12)) == 12  # moving to the end
    assert plots.rest_instant(four_agent_log(steps=8)) == 8


def test_animation_is_real_time_and_ends_one_second_after_motion(tmp_path):
    log = _parks_at(4)
    frames, ms = plots.animation_timing(log)
    assert frames == [0, 1, 2, 3, 4]
    assert ms == [500, 500, 500, 500, 1000]  # frame duration dt, then a one-second hold
    path = plots.animate(log, tmp_path / "a.gif", dpi=40)
    with Image.open(path) as im:
        assert im.n_frames == 5
        got = []
        for f in range(im.n_frames):
            im.seek(f)
            got.append(im.info["duration"])
    assert got == ms and sum(got) == 4 * 500 + 1000
    frames, ms = plots.animation_timing(log, tail=None)  # every instant, the last one held dt
    assert frames == list(range(13)) and set(ms) == {500}
    frames, ms = plots.animation_timing(log, every=2, fps=10)
    assert frames == [0, 2, 4] and ms == [100, 100, 100]
    frames, ms = plots.animation_timing(log, every=3)  # real time: a frame lasts until the next one
    assert frames == [0, 3, 4] and ms == [1500, 500, 1000]


def test_animation_frame_shows_ids_obstacles_plans_and_announced_sets():
    log = four_agent_log(steps=8)
    s = [0.0, 0.05, 0.1, 0.15, 0.2]  # horizon 4: s(0..4)
    log = replace(log, params={**log.params, "agents": {k: {**v, "s": s} for k, v in log.params["agents"].items()}})
    k = 3
    fig = plots.animation_frame(log, k)
    ax = fig.axes[0]
    texts = {t.get_text() for t in ax.texts}
    assert set(log.agent_ids) <= texts
    assert {o.id for o in log.scenario.obstacles} <= texts
    assert any(t.startswith(f"step {k}") for t in texts)
    for i, aid in enumerate(log.agent_ids):
        plan = next(ln for ln in ax.get_lines() if ln.get_label() == f"{aid} plan")
        assert np.allclose(plan.get_xydata(), log.plans[i, k, :, :2])
        sets = next(
            c for c in ax.collections if isinstance(c, PolyCollection) and c.get_label() == f"{aid} announced set"
        )
        paths = sets.get_paths()
        assert len(paths) == log.scenario.horizon  # stages 1..N
        body = log.scenario.agents[i].body
        for n, p in enumerate(paths, start=1):
            # the announced set is the body at the announced pose + the disc B(s(k)) (formulation §4.3)
            placed = body.transform(log.plans[i, k, n, :2], float(log.plans[i, k, n, 2]))
            d = [point_polygon_distance(v, placed) for v in p.vertices[:-1]]
            assert np.allclose(d, s[n], atol=1e-9)
    fig.canvas.draw()


def test_animation_without_margins_draws_no_sets_and_real_gif(tmp_path, paper_short):
    log = four_agent_log(steps=4)
    ax = plots.animation_frame(log, 1).axes[0]
    assert all(len(c.get_paths()) == 0 for c in ax.collections if isinstance(c, PolyCollection))
    path = plots.animate(paper_short, tmp_path / "p.gif", dpi=30)
    frames, ms = plots.animation_timing(paper_short)
    with Image.open(path) as im:
        assert im.n_frames == len(frames) == paper_short.states.shape[1]  # still moving at step 10
    assert ms[:-1] == [600] * (len(frames) - 1) and ms[-1] == 1000
