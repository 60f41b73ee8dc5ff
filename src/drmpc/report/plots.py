"""Figures of a run: pure functions ``RunLog -> matplotlib.figure.Figure`` (paper Figs. 3-7) and a GIF.

Nothing here touches pyplot's global state or calls ``plt.show()``: figures are plain
:class:`matplotlib.figure.Figure` objects rendered with the Agg canvas, so everything runs headless. The
caller owns a returned figure (save it with ``fig.savefig`` or show it in a notebook).

Colours are stable per agent index (:func:`agent_color`); agent 1 of the paper is index 0 here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from ..core import write_with
from . import metrics

if TYPE_CHECKING:
    from ..log import RunLog


OBSTACLE_FACE = "0.3"
OBSTACLE_EDGE = "0.15"
_GOLDEN = 0.6180339887498949


def agent_color(i: int) -> tuple[float, float, float, float]:
    """The colour of agent ``i``: tab10 for the first ten, then well-spread hues (stable per index)."""
    if i < 10:
        return tuple(colormaps["tab10"](i))  # type: ignore[return-value]
    hue = (0.05 + i * _GOLDEN) % 1.0
    return tuple(colormaps["hsv"](hue))  # type: ignore[return-value]


def _label(log: RunLog, i: int) -> str:
    return str(log.agent_ids[i])


def _empty(ax: Axes, message: str) -> None:
    ax.text(0.5, 0.5, message, ha="center", va="center", transform=ax.transAxes, color="0.35")
    ax.set_xticks([])
    ax.set_yticks([])


def _title(log: RunLog, what: str) -> str:
    return f"{what} — {log.scenario.name} ({log.method})"


def _scene_limits(log: RunLog, pad: float = 0.3) -> tuple[float, float, float, float]:
    """Bounding box of everything that moves or matters (paths, goals, obstacles), padded by the body."""
    pts = [np.asarray(log.states, float)[..., :2].reshape(-1, 2)]
    pts += [np.array([a.goal for a in log.scenario.agents], float).reshape(-1, 2)]
    pts += [o.polytope.vertices for o in log.scenario.obstacles]
    P = np.concatenate(pts, axis=0)
    P = P[np.all(np.isfinite(P), axis=1)]
    if P.size == 0:
        x0, x1, y0, y1 = (float(v) for v in log.scenario.workspace)
        return x0, x1, y0, y1
    r = max((a.robot.rho for a in log.scenario.agents), default=0.0) + pad
    (x0, y0), (x1, y1) = P.min(axis=0) - r, P.max(axis=0) + r
    return float(x0), float(x1), float(y0), float(y1)


def _draw_static_scene(ax: Axes, log: RunLog, *, labels: bool = True) -> None:
    x0, x1, y0, y1 = (float(v) for v in log.scenario.workspace)
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=1.0, ls="-", zorder=1))
    for o in log.scenario.obstacles:
        poly = o.polytope
        ax.add_patch(Polygon(poly.vertices, closed=True, fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, zorder=2))
        if labels:
            c = poly.centroid
            ax.text(c[0], c[1], str(o.id), color="w", ha="center", va="center", fontsize=8, zorder=3)
    alphas = metrics.terminal_radii(log)
    for i, a in enumerate(log.scenario.agents):
        col = agent_color(i)
        ax.plot(*a.goal, marker="*", ms=11, color=col, mec="k", mew=0.5, ls="none", zorder=6)
        if alphas[i] is not None:
            ax.add_patch(Circle(a.goal, alphas[i], fill=False, ec=col, ls="--", lw=0.8, zorder=4))


def _world_body(log: RunLog, i: int, state: np.ndarray) -> np.ndarray:
    return log.scenario.agents[i].body.transform(state[:2], float(state[2])).vertices


def plot_trajectories(log: RunLog, *, body_every: int | None = None) -> Figure:
    """Fig. 3: obstacles, head-point paths, bodies every few steps, start/goal markers, terminal sets."""
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax = fig.add_subplot()
    _draw_static_scene(ax, log)
    X = np.asarray(log.states, float)
    T1 = X.shape[1]
    every = body_every if body_every is not None else max(1, (T1 - 1) // 10)
    for i in range(log.scenario.n_agents):
        col = agent_color(i)
        ax.plot(X[i, :, 0], X[i, :, 1], color=col, lw=1.6, label=_label(log, i), zorder=5)
        ks = sorted(set(range(0, T1, every)) | {T1 - 1}) if T1 else []
        for k in ks:
            ax.add_patch(
                Polygon(_world_body(log, i, X[i, k]), closed=True, fc=col, ec=col, alpha=0.18, lw=0.6, zorder=4)
            )
        if T1:
            ax.plot(X[i, 0, 0], X[i, 0, 1], marker="o", ms=6, color=col, mec="k", mew=0.5, ls="none", zorder=6)
    x0, x1, y0, y1 = _scene_limits(log)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(log, "Trajectories"))
    ax.grid(True, lw=0.3, alpha=0.5)
    if 0 < log.scenario.n_agents <= 12:
        ax.legend(loc="best", fontsize=8, title="o start, * goal", title_fontsize=8)
    return fig


def plot_centre_distances(log: RunLog, agent: int | str = 0) -> Figure:
    """Fig. 4: head-point distances from ``agent`` to the others against rho_i + rho_j (top), and the
    exact body-body distances against d_min (bottom; the guarantee is on the polygons)."""
    i = metrics.agent_index(log, agent)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    others = [j for j in range(log.scenario.n_agents) if j != i]
    name = _label(log, i)
    top.set_title(_title(log, f"Distances from agent {name}"))
    if not others:
        _empty(top, "single agent: no other agents")
        _empty(bottom, "single agent: no other agents")
        return fig
    t = np.arange(log.states.shape[1]) * log.dt
    C = metrics.centre_distances(log, i)
    D = metrics.pairwise_distances(log)
    rho_i = metrics.rho(log, i)
    safe = {j: rho_i + metrics.rho(log, j) for j in others}
    single = len(set(safe.values())) == 1
    for j in others:
        col = agent_color(j)
        lab = _label(log, j)
        top.plot(t, C[:, j], color=col, lw=1.4, label=f"{name}–{lab}")
        if not single:
            top.axhline(safe[j], color=col, ls="--", lw=0.9)
        bottom.plot(t, D[:, i, j], color=col, lw=1.4, label=f"{name}–{lab}")
    safe_label = r"safe centre distance $\bar\rho_i+\bar\rho_j$"
    if single:
        top.axhline(safe[others[0]], color="k", ls="--", lw=0.9, label=safe_label)
    else:
        top.plot([], [], color="0.3", ls="--", lw=0.9, label=safe_label)
    bottom.axhline(metrics.d_min(log), color="k", ls="--", lw=0.9, label=r"$d_{min}$")
    bottom.axhline(0.0, color="r", lw=0.6, alpha=0.6)
    top.set_ylabel("head-point distance [m]")
    bottom.set_ylabel("body–body distance [m]")
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(True, lw=0.3, alpha=0.5)
        if len(others) <= 12:
            ax.legend(loc="best", fontsize=8)
    return fig


def plot_vertex_distances(log: RunLog, agent: int | str = 0, obstacle: int | str = 0) -> Figure:
    """Fig. 5: distances from the head point of ``agent`` to every vertex of ``obstacle``, against rho_i."""
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    i = metrics.agent_index(log, agent)
    if not log.scenario.obstacles:
        ax.set_title(_title(log, "Head point to obstacle vertices"))
        _empty(ax, "no obstacles in this scenario")
        return fig
    m = metrics.obstacle_index(log, obstacle)
    V = log.scenario.obstacles[m].polytope.vertices
    Dv = metrics.vertex_distances(log, i, m)
    t = np.arange(Dv.shape[0]) * log.dt
    cmap = colormaps["viridis"]
    for k in range(Dv.shape[1]):
        ax.plot(
            t,
            Dv[:, k],
            color=cmap(k / max(1, Dv.shape[1] - 1) * 0.9),
            lw=1.4,
            label=f"vertex {k + 1} ({V[k, 0]:.3g}, {V[k, 1]:.3g})",
        )
    ax.axhline(metrics.rho(log, i), color="k", ls="--", lw=0.9, label=r"$\bar\rho_i$")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(_title(log, f"Agent {_label(log, i)} to vertices of obstacle {log.scenario.obstacles[m].id}"))
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(loc="best", fontsize=8)
    return fig


def _bound_lines(ax: Axes, bounds: list[float], colors: list[tuple[float, ...]]) -> None:
    uniq = sorted(set(bounds))
    if len(uniq) == 1:
        ax.axhline(uniq[0], color="k", ls="--", lw=0.9, label="bound")
        ax.axhline(-uniq[0], color="k", ls="--", lw=0.9)
        return
    for b, c in zip(bounds, colors, strict=True):
        ax.axhline(b, color=c, ls="--", lw=0.7)
        ax.axhline(-b, color=c, ls="--", lw=0.7)


def plot_inputs(log: RunLog) -> Figure:
    """Fig. 6: v and omega of every agent over time (held over each step), with the bounds."""
    fig = Figure(figsize=(7.0, 5.5), layout="constrained")
    ax_v, ax_w = fig.subplots(2, 1, sharex=True)
    ax_v.set_title(_title(log, "Control inputs"))
    A, T = log.scenario.n_agents, log.n_steps
    if T == 0 or A == 0:
        _empty(ax_v, "no steps were taken")
        _empty(ax_w, "no steps were taken")
        return fig
    U = np.asarray(log.inputs, float)
    edges = np.arange(T + 1) * log.dt
    cols = [agent_color(i) for i in range(A)]
    for i in range(A):
        ax_v.stairs(U[i, :, 0], edges, color=cols[i], lw=1.3, label=_label(log, i), baseline=None)
        ax_w.stairs(U[i, :, 1], edges, color=cols[i], lw=1.3, label=_label(log, i), baseline=None)
    _bound_lines(ax_v, [a.robot.v_max for a in log.scenario.agents], cols)
    _bound_lines(ax_w, [a.robot.omega_max for a in log.scenario.agents], cols)
    ax_v.set_ylabel("v [m/s]")
    ax_w.set_ylabel(r"$\omega$ [rad/s]")
    ax_w.set_xlabel("time [s]")
    for ax in (ax_v, ax_w):
        ax.grid(True, lw=0.3, alpha=0.5)
    if A <= 12:
        ax_v.legend(loc="best", fontsize=8)
    return fig


def plot_input_set(log: RunLog) -> Figure:
    """Fig. 7: every applied (v, omega) inside the input box (left) and the constraint index
    ``max(|v|/v_max, |omega|/omega_max)`` over time against its bound 1 (right)."""
    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    ax_s, ax_i = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
    fig.suptitle(_title(log, "Input constraint satisfaction"))
    A, T = log.scenario.n_agents, log.n_steps
    if T == 0 or A == 0:
        _empty(ax_s, "no steps were taken")
        _empty(ax_i, "no steps were taken")
        return fig
    U = np.asarray(log.inputs, float)
    idx = metrics.input_index(log)
    edges = np.arange(T + 1) * log.dt
    for vm, wm in sorted({(a.robot.v_max, a.robot.omega_max) for a in log.scenario.agents}):
        ax_s.add_patch(Rectangle((-vm, -wm), 2 * vm, 2 * wm, fill=False, ec="k", ls="--", lw=1.0))
    for i in range(A):
        col = agent_color(i)
        ax_s.plot(U[i, :, 0], U[i, :, 1], ls="none", marker=".", ms=5, color=col, alpha=0.8, label=_label(log, i))
        ax_i.stairs(idx[i], edges, color=col, lw=1.2, label=_label(log, i), baseline=None)
    ax_s.plot([], [], color="k", ls="--", lw=1.0, label="input set U")
    ax_s.autoscale_view()
    ax_s.set_xlabel("v [m/s]")
    ax_s.set_ylabel(r"$\omega$ [rad/s]")
    ax_s.grid(True, lw=0.3, alpha=0.5)
    ax_i.axhline(1.0, color="k", ls="--", lw=0.9, label="bound")
    ax_i.set_xlabel("time [s]")
    ax_i.set_ylabel(r"$\max(|v|/\bar v,\ |\omega|/\bar\omega)$")
    ax_i.set_ylim(bottom=0.0, top=max(1.1, float(np.nanmax(idx)) * 1.05 if idx.size else 1.1))
    ax_i.grid(True, lw=0.3, alpha=0.5)
    if A <= 12:
        ax_s.legend(loc="best", fontsize=8)
        ax_i.legend(loc="best", fontsize=8)
    return fig


#: the figures :func:`save_figures` writes, file stem -> function
FIGURES = {
    "fig3_trajectories": plot_trajectories,
    "fig4_centre_distances": plot_centre_distances,
    "fig5_vertex_distances": plot_vertex_distances,
    "fig6_inputs": plot_inputs,
    "fig7_input_set": plot_input_set,
}


def save_figure(fig: Figure, path: Path, dpi: int) -> Path:
    FigureCanvasAgg(fig)
    return write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))


def save_figures(log: RunLog, out_dir: str | os.PathLike[str], *, dpi: int = 120) -> list[Path]:
    """Write the paper figures (``fig3_trajectories.png`` ... ``fig7_input_set.png``) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, fn in FIGURES.items():
        paths.append(save_figure(fn(log), out / f"{stem}.png", dpi))
    return paths


def animate(
    log: RunLog,
    path: str | os.PathLike[str],
    *,
    fps: float = 5.0,
    every: int = 1,
    max_frames: int = 300,
    dpi: int = 80,
    trail: int | None = None,
) -> Path:
    """Write an animated GIF of the run: bodies moving, their trails and the plan applied at each step.

    One frame per ``every`` sampling instants (thinned further to at most ``max_frames``); ``trail``
    limits the trail to that many past instants (None: the whole path). Written atomically.
    """
    from PIL import Image  # pillow is a dependency; imported here to keep module import light

    X = np.asarray(log.states, float)
    A, T1 = X.shape[0], X.shape[1]
    T = log.n_steps
    frames_idx = list(range(0, T1, max(1, int(every))))
    if T1 and frames_idx[-1] != T1 - 1:
        frames_idx.append(T1 - 1)
    if len(frames_idx) > max_frames:
        frames_idx = [frames_idx[int(k)] for k in np.linspace(0, len(frames_idx) - 1, max_frames)]
    plans = np.asarray(log.plans, float)
    has_plans = plans.ndim == 4 and plans.shape[:2] == (A, T) and plans.shape[2] > 0

    fig = Figure(figsize=(6.0, 5.5), dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    _draw_static_scene(ax, log, labels=False)
    x0, x1, y0, y1 = _scene_limits(log)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(log, "Run"), fontsize=9)
    trails, bodies, plan_lines = [], [], []
    for i in range(A):
        col = agent_color(i)
        (tr,) = ax.plot([], [], color=col, lw=1.2, zorder=5)
        (pl,) = ax.plot([], [], color=col, lw=0.7, ls="-", alpha=0.8, zorder=5)
        body = Polygon(np.zeros((3, 2)), closed=True, fc=col, ec="k", lw=0.5, alpha=0.85, zorder=7)
        ax.add_patch(body)
        trails.append(tr)
        plan_lines.append(pl)
        bodies.append(body)
    stamp = ax.text(
        0.02,
        0.98,
        "",
        transform=ax.transAxes,
        ha="left",
        va="top",
        fontsize=9,
        bbox={"fc": "w", "ec": "0.7", "alpha": 0.8},
    )

    images = []
    for k in frames_idx:
        lo = 0 if trail is None else max(0, k - int(trail))
        for i in range(A):
            trails[i].set_data(X[i, lo : k + 1, 0], X[i, lo : k + 1, 1])
            bodies[i].set_xy(_world_body(log, i, X[i, k]))
            if has_plans and k < T:
                plan_lines[i].set_data(plans[i, k, :, 0], plans[i, k, :, 1])
            else:
                plan_lines[i].set_data([], [])
        stamp.set_text(f"step {k}   t = {k * log.dt:.1f} s")
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()))
    if not images:
        raise ValueError("the run has no states to animate")

    duration = max(20, int(round(1000.0 / float(fps))))

    def write(tmp: Path) -> None:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0)

    return write_with(path, write)
