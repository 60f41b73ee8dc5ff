"""Figures of a comparison of methods on one scenario: one run per method side by side, and the closest
distance over time of every method on one axes (README "Peers"; ``benchmarks/peers_figures.py``).

Pure figures like :mod:`drmpc.report.plots` (a :class:`~matplotlib.figure.Figure`, no pyplot state): the
runs are :class:`~drmpc.log.RunLog` s of the same scenario, each at its own control period (the peers run
at dt / k), so every series is drawn against plant time ``t = k * log.dt``. The distances are the exact
body distances of :mod:`drmpc.report.metrics` at the sampling instants of each run; the legend gives each
method's minimum over the continuous motion between them (:func:`drmpc.report.metrics.summarize`), which is
what the verdict uses.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon, Rectangle

from . import metrics
from .plots import OBSTACLE_EDGE, OBSTACLE_FACE, agent_color

if TYPE_CHECKING:
    from ..log import RunLog

#: a method's colour in the distance figure (stable per method name; others cycle through tab10 from 3)
METHOD_COLORS: dict[str, str] = {
    "robust": "tab:blue",
    "orca": "tab:orange",
    "cbf": "tab:green",
    "nominal": "tab:red",
    "capf": "tab:purple",
    "centralized": "tab:brown",
}
#: the bodies drawn along each path every BODY_EVERY seconds of plant time
BODY_EVERY = 2.0


def method_color(method: str, k: int = 0) -> str:
    """The colour of ``method`` (:data:`METHOD_COLORS`, else the ``k``-th of tab10 from its fourth)."""
    return METHOD_COLORS.get(method, f"C{(3 + k) % 10}")


def _check(logs: Mapping[str, RunLog]) -> list[tuple[str, RunLog]]:
    items = list(logs.items())
    if not items:
        raise ValueError("no runs to draw: pass {method: RunLog} with at least one run")
    names = {log.scenario.name for _, log in items}
    if len(names) > 1:
        raise ValueError(f"the runs are of different scenarios ({', '.join(sorted(names))}); compare one scenario")
    return items


def scene_limits(log: RunLog, pad: float = 0.3) -> tuple[float, float, float, float]:
    """The workspace box, widened to anything that left it (paths, goals) by the body radius and ``pad``."""
    x0, x1, y0, y1 = (float(v) for v in log.scenario.workspace)
    P = np.asarray(log.states, float)[..., :2].reshape(-1, 2)
    P = np.concatenate([P, np.array([a.goal for a in log.scenario.agents], float).reshape(-1, 2)])
    P = P[np.all(np.isfinite(P), axis=1)]
    r = max((a.robot.rho for a in log.scenario.agents), default=0.0) + pad
    if P.size:
        x0, y0 = min(x0, float(P[:, 0].min()) - r), min(y0, float(P[:, 1].min()) - r)
        x1, y1 = max(x1, float(P[:, 0].max()) + r), max(y1, float(P[:, 1].max()) + r)
    m = 0.02 * max(x1 - x0, y1 - y0)
    return x0 - m, x1 + m, y0 - m, y1 + m


def plot_compare_trajectories(logs: Mapping[str, RunLog], *, body_every: float = BODY_EVERY) -> Figure:
    """One panel per method (in the given order, titled with the method and its control period): the
    workspace, the obstacles, every head point's path, the body every ``body_every`` s of plant time,
    starts and goals; the same limits on every panel, so the panels compare at a glance."""
    items = _check(logs)
    ref = items[0][1]
    lims = np.array([scene_limits(log) for _, log in items])
    x0, x1, y0, y1 = float(lims[:, 0].min()), float(lims[:, 1].max()), float(lims[:, 2].min()), float(lims[:, 3].max())
    side = 4.2
    ratio = float(np.clip((y1 - y0) / max(x1 - x0, 1e-9), 0.25, 4.0))
    fig = Figure(figsize=(side * len(items) + 1.6, side * ratio + 0.9), layout="constrained")
    axes = fig.subplots(1, len(items), squeeze=False, sharex=True, sharey=True)[0]
    for ax, (method, log) in zip(axes, items, strict=True):
        sc = log.scenario
        wx0, wx1, wy0, wy1 = (float(v) for v in sc.workspace)
        ax.add_patch(Rectangle((wx0, wy0), wx1 - wx0, wy1 - wy0, fill=False, ec="k", lw=1.0, zorder=1))
        for o in sc.obstacles:
            ax.add_patch(Polygon(o.polytope.vertices, closed=True, fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, zorder=2))
        X = np.asarray(log.states, float)
        every = max(1, int(round(body_every / float(log.dt))))
        for i, a in enumerate(sc.agents):
            col = agent_color(i)
            ax.plot(X[i, :, 0], X[i, :, 1], color=col, lw=1.4, zorder=5)
            for k in range(0, X.shape[1], every):
                V = a.body.transform(X[i, k, :2], float(X[i, k, 2])).vertices
                ax.add_patch(Polygon(V, closed=True, fc=col, ec=col, alpha=0.15, lw=0.5, zorder=4))
            if X.shape[1]:
                ax.plot(*X[i, 0, :2], marker="o", ms=4, color=col, mec="k", mew=0.5, ls="none", zorder=6)
            ax.plot(*a.goal, marker="*", ms=11, mfc="none", mec=col, mew=1.2, ls="none", zorder=9)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_title(f"{method} (control period {float(log.dt):g} s, {X.shape[1] - 1} steps)", fontsize=10)
    axes[0].set_ylabel("y [m]")
    grey = "0.3"
    handles = [
        Line2D([], [], marker="o", ms=4, color=grey, mec="k", mew=0.5, ls="none", label="start"),
        Line2D([], [], marker="*", ms=10, mfc="none", mec=grey, mew=1.2, ls="none", label="goal"),
        Patch(fc=grey, alpha=0.15, ec=grey, label=f"body every {body_every:g} s"),
    ]
    if ref.scenario.obstacles:
        handles.append(Patch(fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, label="obstacle"))
    axes[-1].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    fig.suptitle(f"Trajectories — {ref.scenario.name}, seed {ref.scenario.seed}, one run per method")
    return fig


def min_distance_series(log: RunLog) -> dict[str, np.ndarray]:
    """``{"time": (T+1,), "agents": (T+1,), "obstacles": (T+1,)}``: plant time and, at each sampling
    instant, the smallest exact body-body and body-obstacle distance (``inf`` where there is no pair)."""
    D = metrics.pairwise_distances(log)
    O = metrics.obstacle_distances(log)  # noqa: E741
    T1 = np.asarray(log.states).shape[1]
    agents = D.reshape(T1, -1).min(axis=1) if D.size else np.full(T1, np.inf)
    obstacles = O.reshape(T1, -1).min(axis=1) if O.size else np.full(T1, np.inf)
    return {"time": np.arange(T1) * float(log.dt), "agents": agents, "obstacles": obstacles}


def plot_min_distance(
    logs: Mapping[str, RunLog], *, summaries: Mapping[str, Mapping[str, Any]] | None = None
) -> Figure:
    """The closest body-body distance (solid) and body-obstacle distance (dashed, when the scene has
    obstacles) over plant time, one colour per method, with ``d_min`` and 0 as reference lines; each
    legend entry gives the method's minimum over the continuous motion (``summaries``: the runs'
    :func:`~drmpc.report.metrics.summarize`, computed when not given). The y axis starts below the lowest
    curve and at most 0."""
    items = _check(logs)
    fig = Figure(figsize=(8.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    dmin = float(metrics.d_min(items[0][1]))
    lowest, highest = 0.0, dmin
    has_obstacles = bool(items[0][1].scenario.obstacles)
    for k, (method, log) in enumerate(items):
        s = min_distance_series(log)
        summ = summaries[method] if summaries is not None and method in summaries else metrics.summarize(log)
        cont = (summ.get("min_agent_distance_continuous") or {}).get("value")
        col = method_color(method, k)
        label = f"{method} ({float(log.dt):g} s): min agent–agent {cont:.3f} m" if cont is not None else method
        ax.plot(s["time"], s["agents"], color=col, lw=1.4, label=label)
        finite = s["agents"][np.isfinite(s["agents"])]
        if has_obstacles:
            obs = (summ.get("min_obstacle_distance_continuous") or {}).get("value")
            text = f"{method}: min agent–obstacle {obs:.3f} m" if obs is not None else f"{method}: agent–obstacle"
            ax.plot(s["time"], s["obstacles"], color=col, lw=1.1, ls="--", label=text)
            finite = np.concatenate([finite, s["obstacles"][np.isfinite(s["obstacles"])]])
        if finite.size:
            lowest, highest = min(lowest, float(finite.min())), max(highest, float(finite.max()))
    ax.axhline(dmin, color="k", lw=0.9, ls=":", label=f"d_min = {dmin:g} m")
    ax.axhline(0.0, color="k", lw=0.8)
    span = highest - lowest
    ax.set_ylim(lowest - 0.03 * span - 0.02, highest + 0.05 * span)
    ax.set_xlim(0.0, max(float(np.asarray(log.states).shape[1] - 1) * float(log.dt) for _, log in items))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("closest distance between bodies [m]")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    ref = items[0][1].scenario
    fig.suptitle(f"Closest distance over time — {ref.name}, seed {ref.seed} (sampled at each method's own rate)")
    return fig
