"""The comparison figures: which methods and pairs are drawn, their labels, the shared limits, the series."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from drmpc.report import compare_plots  # noqa: E402
from synthetic_logs import make_log, stationary  # noqa: E402

OBSTACLE = ((-0.5, 3.0), (0.5, 3.0), (0.5, 4.0), (-0.5, 4.0))  # a unit square, its lower edge at y = 3


def pair(dt: float, steps: int, method: str, gap_end: float, *, name: str = "synthetic"):
    """Two unit boxes on the x axis (centres -2 and 2 at the start) closing in to a gap of ``gap_end`` m
    by the last instant, at heading 0, the scene's one obstacle above them."""
    X = stationary([(-2.0, 0.0, 0.0), (2.0, 0.0, 0.0)], steps)
    end = (gap_end + 1.0) / 2.0  # centre distance gap + 1 (the boxes are 1 m wide)
    X[0, :, 0] = np.linspace(-2.0, -end, steps + 1)
    X[1, :, 0] = np.linspace(2.0, end, steps + 1)
    return make_log(X, np.zeros((2, steps, 2)), dt=dt, method=method, name=name, obstacles=[OBSTACLE])


@pytest.fixture(scope="module")
def logs():
    # the same scene at two control periods, as a peer (dt / k) next to a DMPC (dt): 4 s of plant time each
    return {"robust": pair(0.5, 8, "robust", 1.0), "orca": pair(0.25, 16, "orca", 0.5)}


def test_trajectories_one_panel_per_method_in_order_with_shared_limits(logs):
    fig = compare_plots.plot_compare_trajectories(logs)
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title().split(" ")[0] for ax in axes] == ["robust", "orca"]
    assert "0.5 s" in axes[0].get_title() and "0.25 s" in axes[1].get_title()
    assert "8 steps" in axes[0].get_title() and "16 steps" in axes[1].get_title()
    assert axes[0].get_xlim() == axes[1].get_xlim() and axes[0].get_ylim() == axes[1].get_ylim()
    x0, x1 = axes[0].get_xlim()
    y0, y1 = axes[0].get_ylim()
    assert x0 <= -10.0 and x1 >= 10.0 and y0 <= -10.0 and y1 >= 10.0  # the workspace (synthetic: +-10 m)
    for ax, log in zip(axes, logs.values(), strict=True):
        paths = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
        assert len(paths) == 2  # one path per robot
        for ln, i in zip(paths, range(2), strict=True):
            np.testing.assert_allclose(ln.get_xdata(), log.states[i, :, 0])
    assert "synthetic" in fig.get_suptitle() and "seed" in fig.get_suptitle()  # the scene's name and seed
    fig.canvas.draw()


def test_min_distance_draws_each_method_agents_and_obstacles_with_references(logs):
    fig = compare_plots.plot_min_distance(logs)
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.get_lines()]
    solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-" and not ln.get_label().startswith("_")]
    assert [ln.get_label().split(" ")[0] for ln in solid] == ["robust", "orca"]
    assert "min agent–agent 1.000 m" in solid[0].get_label()  # the continuous minimum: the gap at the end
    assert "min agent–agent 0.500 m" in solid[1].get_label()
    dashed = [lab for lab in labels if "agent–obstacle" in lab]
    assert len(dashed) == 2  # the scene has an obstacle: one dashed series per method
    assert any(lab.startswith("d_min = 0.05") for lab in labels)
    # plant time on x: both runs span 4 s whatever their period; the y axis starts below 0 and the lowest curve
    for ln, log in zip(solid, logs.values(), strict=True):
        assert ln.get_xdata()[-1] == pytest.approx(4.0)
        assert len(ln.get_xdata()) == log.states.shape[1]
    assert ax.get_xlim() == pytest.approx((0.0, 4.0))
    assert ax.get_ylim()[0] < 0.0 and ax.get_ylim()[1] >= 3.0  # the start's 3 m gap is inside
    fig.canvas.draw()


def test_min_distance_series_is_the_exact_gap():
    log = pair(0.5, 4, "robust", 0.5)
    s = compare_plots.min_distance_series(log)
    np.testing.assert_allclose(s["time"], [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(s["agents"], np.linspace(3.0, 0.5, 5), atol=1e-9)  # centre distance - 1 m
    # the boxes' tops are at y = 0.5, the obstacle's lower edge at y = 3: 2.5 m while a box is under it,
    # else the corner-to-corner distance
    lhs = np.abs(log.states[0, :, 0]) - 0.5 - 0.5  # horizontal gap of the nearer box's corner to the square
    want = np.hypot(np.maximum(lhs, 0.0), 2.5)
    np.testing.assert_allclose(s["obstacles"], want, atol=1e-9)


def test_no_obstacles_no_dashed_series_and_bad_input():
    X = stationary([(-2.0, 0.0, 0.0), (2.0, 0.0, 0.0)], 3)
    logs = {"cbf": make_log(X, dt=0.5, method="cbf")}
    fig = compare_plots.plot_min_distance(logs)
    assert not [ln for ln in fig.axes[0].get_lines() if "obstacle" in ln.get_label()]
    with pytest.raises(ValueError, match="no runs"):
        compare_plots.plot_compare_trajectories({})
    other = {"robust": pair(0.5, 4, "robust", 1.0), "orca": pair(0.5, 4, "orca", 1.0, name="elsewhere")}
    with pytest.raises(ValueError, match="different scenarios"):
        compare_plots.plot_min_distance(other)
