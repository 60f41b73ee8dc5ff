"""Figures and the animation: headless, every figure builds, degenerate runs do not crash."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PIL import Image  # noqa: E402

from drmpc.report import plots
from synthetic_logs import four_agent_log, make_log, stationary  # noqa: E402

PLOTS = [
    plots.plot_trajectories,
    plots.plot_centre_distances,
    plots.plot_vertex_distances,
    plots.plot_inputs,
    plots.plot_input_set,
]


@pytest.fixture(scope="module")
def log():
    return four_agent_log(steps=8)


@pytest.mark.parametrize("fn", PLOTS, ids=lambda f: f.__name__)
def test_figures_build(fn, log):
    fig = fn(log)
    assert isinstance(fig, Figure)
    assert fig.axes
    assert any(ax.has_data() for ax in fig.axes)
    fig.canvas.draw()  # renders without error


@pytest.mark.parametrize("fn", PLOTS, ids=lambda f: f.__name__)
def test_single_agent_without_obstacles(fn):
    X = stationary([(0.0, 0.0, 0.2)], 4)
    X[0, :, 0] = np.linspace(0, 1, 5)
    log = make_log(X, np.full((1, 4, 2), 0.3))
    fig = fn(log)
    assert isinstance(fig, Figure) and fig.axes
    fig.canvas.draw()


@pytest.mark.parametrize("fn", PLOTS, ids=lambda f: f.__name__)
def test_run_without_steps(fn):
    log = make_log(stationary([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0)], 0))
    fig = fn(log)
    assert fig.axes
    fig.canvas.draw()


def test_trajectory_figure_content(log):
    fig = plots.plot_trajectories(log)
    ax = fig.axes[0]
    # one path per agent in its colour; obstacles drawn dark grey; terminal circles present (alpha known)
    paths = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == log.states.shape[1]]
    assert len(paths) == log.scenario.n_agents
    for i, ln in enumerate(paths):
        assert matplotlib.colors.same_color(ln.get_color(), plots.agent_color(i))
    faces = [p.get_facecolor() for p in ax.patches]
    assert sum(matplotlib.colors.same_color(f, plots.OBSTACLE_FACE) for f in faces) == len(log.scenario.obstacles)
    assert any(type(p).__name__ == "Circle" for p in ax.patches)


def test_centre_distance_figure_has_two_panels(log):
    fig = plots.plot_centre_distances(log, agent="r1")
    assert len(fig.axes) == 2
    top, bottom = fig.axes
    assert len([ln for ln in top.get_lines() if len(ln.get_xdata()) > 2]) == 3  # r1 to r2, r3, r4


def test_input_set_figure_has_both_panels(log):
    fig = plots.plot_input_set(log)
    assert len(fig.axes) == 2


def test_agent_colours_are_stable_and_distinct():
    cols = [plots.agent_color(i) for i in range(64)]
    assert cols == [plots.agent_color(i) for i in range(64)]
    assert len({tuple(np.round(c, 6)) for c in cols[:10]}) == 10


def test_save_figures_writes_pngs(log, tmp_path):
    paths = plots.save_figures(log, tmp_path)
    names = [p.name for p in paths]
    assert names == [
        "fig3_trajectories.png",
        "fig4_centre_distances.png",
        "fig5_vertex_distances.png",
        "fig6_inputs.png",
        "fig7_input_set.png",
    ]
    for p in paths:
        with Image.open(p) as im:
            assert im.format == "PNG" and im.size[0] > 300
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(names)  # no temporary files left


def test_animation_has_several_frames(log, tmp_path):
    path = plots.animate(log, tmp_path / "run.gif", fps=10, dpi=50)
    assert path.exists()
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == log.states.shape[1]
    assert [x.name for x in tmp_path.iterdir()] == ["run.gif"]


def test_animation_thins_frames(log, tmp_path):
    path = plots.animate(log, tmp_path / "run.gif", every=3, max_frames=3, dpi=40, trail=2)
    with Image.open(path) as im:
        assert 1 < im.n_frames <= 3


def test_announced_sets_are_drawn_disc_grown():
    """The animation draws an announced set as the body + B(s(k)) (disc growth, formulation §4.3): every point
    of the outline lies at distance s from the body (exact geometry), and the outline's extent matches."""
    from drmpc.core import box, disc_grown_outline, point_polygon_distance

    body = box(0.4, 0.3, (-0.15, 0.0))
    for r in (0.05, 0.3, 0.78):
        out = disc_grown_outline(body.vertices, r, arc_points=9)
        d = [point_polygon_distance(p, body) for p in out]
        assert np.allclose(d, r, atol=1e-9)
        # the face-wise grown box would reach r*sqrt(2) beyond a corner; the disc-grown set only r
        assert np.max(np.linalg.norm(out - body.vertices.mean(axis=0), axis=1)) <= np.hypot(0.2, 0.15) + r + 1e-9
