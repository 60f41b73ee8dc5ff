"""Figures of a run: pure functions ``RunLog -> matplotlib.figure.Figure`` (paper Figs. 3-7) and a GIF.

Nothing here touches pyplot's global state or calls ``plt.show()``: figures are plain
:class:`matplotlib.figure.Figure` objects rendered with the Agg canvas, so everything runs headless. The
caller owns a returned figure (save it with ``fig.savefig`` or show it in a notebook).

Figs. 4 and 5 show what binds: the exact body distances (:func:`drmpc.report.metrics.pairwise_distances`,
:func:`~drmpc.report.metrics.obstacle_distances`) of the closest agent-agent and agent-obstacle pairs of the
run against d_min, over the whole run and zoomed near the minimum. Colours are stable per agent index
(:func:`agent_color`), and so are line styles (:func:`agent_linestyle`); agent 1 of the paper is index 0 here.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Rectangle

from ..core import Polytope, disc_grown_outline, write_with
from . import metrics

if TYPE_CHECKING:
    from ..log import RunLog


OBSTACLE_FACE = "0.3"
OBSTACLE_EDGE = "0.15"
#: how many pairs Figs. 4 and 5 draw when the run has more (the closest ones)
CLOSEST_PAIRS = 4
#: line styles per agent (cycled), so that agents whose lines overlap stay apart (Fig. 6)
LINESTYLES: tuple[str | tuple[float, tuple[float, ...]], ...] = (
    "-",
    (0, (5.0, 2.0)),
    (0, (1.0, 1.5)),
    (0, (6.0, 2.0, 1.5, 2.0)),
    (0, (3.0, 1.5, 1.0, 1.5, 1.0, 1.5)),
    (0, (9.0, 3.0)),
)
#: legend placement outside the axes, to their right
_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0, "fontsize": 8}
_GOLDEN = 0.6180339887498949


def agent_color(i: int) -> tuple[float, float, float, float]:
    """The colour of agent ``i``: tab10 for the first ten, then well-spread hues (stable per index)."""
    if i < 10:
        return tuple(colormaps["tab10"](i))  # type: ignore[return-value]
    hue = (0.05 + i * _GOLDEN) % 1.0
    return tuple(colormaps["hsv"](hue))  # type: ignore[return-value]


def agent_linestyle(i: int) -> str | tuple[float, tuple[float, ...]]:
    """The line style of agent ``i`` (cycles through :data:`LINESTYLES`; with the colour, stable per index)."""
    return LINESTYLES[i % len(LINESTYLES)]


def _label(log: RunLog, i: int) -> str:
    return str(log.agent_ids[i])


def _empty(ax: Axes, message: str) -> None:
    ax.text(0.5, 0.5, message, ha="center", va="center", transform=ax.transAxes, color="0.35")
    ax.set_xticks([])
    ax.set_yticks([])


def _title(log: RunLog, what: str) -> str:
    return f"{what} — {log.scenario.name} ({log.method})"


def _scene_limits(log: RunLog, pad: float = 0.3) -> tuple[float, float, float, float]:
    """Bounding box of the workspace boundary, the obstacles and everything that moves (paths and goals,
    padded by the body radius and ``pad``), with a small margin."""
    movers = np.concatenate(
        [
            np.asarray(log.states, float)[..., :2].reshape(-1, 2),
            np.array([a.goal for a in log.scenario.agents], float).reshape(-1, 2),
        ]
    )
    r = max((a.robot.rho for a in log.scenario.agents), default=0.0) + pad
    x0, x1, y0, y1 = (float(v) for v in log.scenario.workspace)
    lo, hi = [np.array([x0, y0])], [np.array([x1, y1])]
    if not np.all(np.isfinite([x0, x1, y0, y1])):
        lo, hi = [np.array([-1.0, -1.0])], [np.array([1.0, 1.0])]
    movers = movers[np.all(np.isfinite(movers), axis=1)]
    if movers.size:
        lo.append(movers.min(axis=0) - r)
        hi.append(movers.max(axis=0) + r)
    for o in log.scenario.obstacles:
        lo.append(o.polytope.vertices.min(axis=0))
        hi.append(o.polytope.vertices.max(axis=0))
    (x0, y0), (x1, y1) = np.min(lo, axis=0), np.max(hi, axis=0)
    m = 0.02 * max(x1 - x0, y1 - y0)  # the boundary line stays inside the axes
    return float(x0 - m), float(x1 + m), float(y0 - m), float(y1 + m)


def _scene_axes_size(log: RunLog, long_side: float) -> tuple[float, float]:
    """Width and height [in] of a scene axes whose aspect follows the scene (clamped to 1:4 .. 4:1)."""
    x0, x1, y0, y1 = _scene_limits(log)
    r = float(np.clip((x1 - x0) / max(y1 - y0, 1e-9), 0.25, 4.0))
    return (long_side, long_side / r) if r >= 1.0 else (long_side * r, long_side)


def _setup_scene(ax: Axes, log: RunLog) -> None:
    x0, x1, y0, y1 = _scene_limits(log)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _obstacle_label(ax: Axes, poly: Polytope, text: str, pt_per_m: float) -> None:
    """The obstacle's id inside its polygon when the text fits there, else just above it."""
    c = poly.centroid
    for fs in (8.0, 6.5):
        w, h = 0.62 * fs * len(text) / pt_per_m, 1.25 * fs / pt_per_m  # text box [m] (DejaVu Sans)
        corners = c + np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
        if all(poly.contains(q) for q in corners):
            ax.text(*c, text, color="w", ha="center", va="center", fontsize=fs, zorder=3)
            return
    V = poly.vertices
    top = V[np.argmax(V[:, 1])]
    ax.text(c[0], top[1] + 2.0 / pt_per_m, text, color=OBSTACLE_EDGE, ha="center", va="bottom", fontsize=7.0, zorder=3)


def _draw_static_scene(ax: Axes, log: RunLog, pt_per_m: float, *, labels: bool = True) -> None:
    x0, x1, y0, y1 = (float(v) for v in log.scenario.workspace)
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=1.0, ls="-", zorder=1))
    for o in log.scenario.obstacles:
        poly = o.polytope
        ax.add_patch(Polygon(poly.vertices, closed=True, fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, zorder=2))
        if labels:
            _obstacle_label(ax, poly, str(o.id), pt_per_m)
    alphas = metrics.terminal_radii(log)
    for i, a in enumerate(log.scenario.agents):
        col = agent_color(i)
        # the goal on top of everything, hollow: a start (filled circle) at the same point stays visible
        ax.plot(*a.goal, marker="*", ms=13, mfc="none", mec=col, mew=1.4, ls="none", zorder=9)
        if alphas[i] is not None and alphas[i] > 0:
            ax.add_patch(Circle(a.goal, alphas[i], fill=False, ec=col, ls="--", lw=0.8, zorder=4))


def _world_body(log: RunLog, i: int, state: np.ndarray) -> np.ndarray:
    return log.scenario.agents[i].body.transform(state[:2], float(state[2])).vertices


def _time_text(t: float) -> str:
    return f"t = {round(t, 2):g} s"


def _body_instants(X: np.ndarray, every: int, apart: float) -> list[int]:
    """Instants 0, every, 2 every, ..., and the last, without bodies that would cover the one drawn before."""
    T1 = X.shape[0]
    ks: list[int] = []
    for k in sorted(set(range(0, T1, every)) | {T1 - 1}) if T1 else []:
        if not np.all(np.isfinite(X[k])):
            continue
        if ks and np.hypot(*(X[k, :2] - X[ks[-1], :2])) < apart and abs(X[k, 2] - X[ks[-1], 2]) < 0.3:
            continue
        ks.append(k)
    return ks


def plot_trajectories(log: RunLog, *, body_every: int | None = None) -> Figure:
    """Fig. 3: obstacles, head-point paths, bodies every few steps with their times, start/goal markers,
    terminal sets; the axes cover the whole workspace and the legend sits right of them."""
    ax_w, ax_h = _scene_axes_size(log, 6.0)
    fig = Figure(figsize=(ax_w + 2.4, ax_h + 0.9), layout="constrained")
    ax = fig.add_subplot()
    x0, x1, _, _ = _scene_limits(log)
    _draw_static_scene(ax, log, 72.0 * ax_w / (x1 - x0))
    X = np.asarray(log.states, float)
    T1 = X.shape[1]
    every = body_every if body_every is not None else max(1, (T1 - 1) // 10)
    for i in range(log.scenario.n_agents):
        col = agent_color(i)
        ax.plot(X[i, :, 0], X[i, :, 1], color=col, lw=1.6, label=_label(log, i), zorder=5)
        for k in _body_instants(X[i], every, apart=log.scenario.agents[i].robot.rho):
            V = _world_body(log, i, X[i, k])
            ax.add_patch(Polygon(V, closed=True, fc=col, ec=col, alpha=0.18, lw=0.6, zorder=4))
            ax.text(
                V[:, 0].mean(), V[:, 1].max(), _time_text(k * log.dt), color=col, fontsize=6.5, ha="center",
                va="bottom", zorder=8, bbox={"fc": "w", "ec": "none", "alpha": 0.6, "pad": 0.5},
            )  # fmt: skip
        if T1:
            ax.plot(X[i, 0, 0], X[i, 0, 1], marker="o", ms=5, color=col, mec="k", mew=0.5, ls="none", zorder=6)
    _setup_scene(ax, log)
    ax.set_title(_title(log, "Trajectories"))
    ax.grid(True, lw=0.3, alpha=0.5)
    handles, _ = ax.get_legend_handles_labels()
    if log.scenario.n_agents > 12:
        handles = []
    grey = "0.3"
    handles += [
        Line2D([], [], marker="o", ms=5, color=grey, mec="k", mew=0.5, ls="none", label="start"),
        Line2D([], [], marker="*", ms=11, mfc="none", mec=grey, mew=1.2, ls="none", label="goal"),
        Patch(fc=grey, alpha=0.18, ec=grey, label="body at time t"),
    ]
    if any(a is not None and a > 0 for a in metrics.terminal_radii(log)):
        handles.append(Line2D([], [], color=grey, ls="--", lw=0.8, label=r"terminal set ($\alpha$)"))
    if log.scenario.obstacles:
        handles.append(Patch(fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, label="obstacle"))
    ax.legend(handles=handles, **_OUTSIDE)
    return fig


def _series_min(d: np.ndarray) -> tuple[float, int]:
    """Smallest finite value of a series and its instant (``inf, -1``: none)."""
    ok = np.isfinite(d)
    if not ok.any():
        return float("inf"), -1
    k = int(np.flatnonzero(ok)[np.argmin(d[ok])])
    return float(d[k]), k


def _closest(series: list[tuple[str, np.ndarray]], k: int) -> list[tuple[str, np.ndarray]]:
    """The ``k`` series whose minimum is smallest (all of them when there are at most ``k``), closest first."""
    mins = [_series_min(d)[0] for _, d in series]
    order = sorted(range(len(series)), key=lambda n: mins[n])  # stable: ties keep the pair order
    return [series[n] for n in order[: max(1, int(k))] if np.isfinite(mins[n])]


def agent_pairs(log: RunLog, agent: int | str | None = None) -> list[tuple[str, np.ndarray]]:
    """``("a2-a4", distances (T+1,))`` for every agent pair (those of ``agent`` only, when given): exact
    body-body distances from :func:`metrics.pairwise_distances`."""
    D = metrics.pairwise_distances(log)
    A = log.scenario.n_agents
    only = None if agent is None else metrics.agent_index(log, agent)
    return [
        (f"{_label(log, i)}-{_label(log, j)}", D[:, i, j])
        for i in range(A)
        for j in range(i + 1, A)
        if only is None or only in (i, j)
    ]


def obstacle_pairs(
    log: RunLog, agent: int | str | None = None, obstacle: int | str | None = None
) -> list[tuple[str, np.ndarray]]:
    """``("a4/O2", distances (T+1,))`` for every agent-obstacle pair (restricted to ``agent`` and/or
    ``obstacle`` when given): exact body-obstacle distances from :func:`metrics.obstacle_distances`."""
    D = metrics.obstacle_distances(log)
    ai = None if agent is None else metrics.agent_index(log, agent)
    mi = None if obstacle is None else metrics.obstacle_index(log, obstacle)
    return [
        (f"{_label(log, i)}/{o.id}", D[:, i, m])
        for i in range(log.scenario.n_agents)
        for m, o in enumerate(log.scenario.obstacles)
        if ai in (None, i) and mi in (None, m)
    ]


def _zoom_limits(lowest: float, dmin: float) -> tuple[float, float]:
    """y-range of the zoom panel: from contact (or the deepest penetration) to a few times d_min / the minimum."""
    lo = min(0.0, lowest)
    hi = 2.5 * max(lowest, dmin, 1e-3)
    pad = 0.08 * (hi - lo)
    return lo - pad, hi


def _distance_figure(log: RunLog, what: str, series: list[tuple[str, np.ndarray]], total: int, empty: str) -> Figure:
    """Two panels of body distances against d_min: the whole run (top) and a zoom near the minimum (bottom)."""
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    full, zoom = fig.subplots(2, 1, sharex=True)
    shown = f"all {total}" if len(series) == total else f"the {len(series)} closest of {total}"
    full.set_title(_title(log, f"{what}: exact body distances ({shown})"))
    if not series:
        _empty(full, empty)
        _empty(zoom, empty)
        return fig
    t = np.arange(log.states.shape[1]) * log.dt
    dmin = metrics.d_min(log)
    cmap = colormaps["Dark2"]
    for n, (label, d) in enumerate(series):
        style = {"color": cmap(n % 8), "ls": LINESTYLES[n % len(LINESTYLES)], "lw": 1.5, "label": label}
        for ax in (full, zoom):
            ax.plot(t, d, marker="." if len(t) == 1 else None, **style)
    lowest, k = _series_min(series[0][1])
    for ax in (full, zoom):
        ax.axhline(dmin, color="k", ls="--", lw=1.0, label=rf"$d_{{min}}$ = {dmin:g} m")
        ax.axhline(0.0, color="r", lw=0.7, alpha=0.7, label="contact (0 m)")
        ax.plot([t[k]], [lowest], ls="none", marker="o", ms=7, mfc="none", mec="k", label="closest")
        ax.set_ylabel("body distance [m]")
        ax.grid(True, lw=0.3, alpha=0.5)
    top = max(float(np.nanmax(np.where(np.isfinite(d), d, np.nan))) for _, d in series)
    full.set_ylim(_zoom_limits(lowest, dmin)[0], max(top, dmin) * 1.05)
    zoom.set_ylim(*_zoom_limits(lowest, dmin))
    zoom.set_title(
        f"near the minimum: {series[0][0]} {lowest:.4f} m at {_time_text(t[k])} "
        f"({lowest - dmin:+.4f} m from $d_{{min}}$)",
        fontsize=9,
    )
    zoom.set_xlabel("time [s]")
    full.legend(**_OUTSIDE)
    return fig


def plot_agent_distances(log: RunLog, agent: int | str | None = None, *, k: int = CLOSEST_PAIRS) -> Figure:
    """Fig. 4: body-body distances of the ``k`` closest agent pairs of the run (all when there are at most
    ``k``; only ``agent``'s pairs when given) against d_min, over the run and zoomed near the minimum."""
    pairs = agent_pairs(log, agent)
    return _distance_figure(log, "Closest agent pairs", _closest(pairs, k), len(pairs), "single agent: no pairs")


def plot_obstacle_distances(
    log: RunLog, agent: int | str | None = None, obstacle: int | str | None = None, *, k: int = CLOSEST_PAIRS
) -> Figure:
    """Fig. 5: body-obstacle distances of the ``k`` closest agent-obstacle pairs (all when there are at most
    ``k``; restricted to ``agent`` / ``obstacle`` when given) against d_min, over the run and zoomed."""
    if not log.scenario.obstacles or not log.scenario.n_agents:
        return _distance_figure(log, "Closest agent–obstacle pairs", [], 0, "no obstacles in this scenario")
    pairs = obstacle_pairs(log, agent, obstacle)
    return _distance_figure(log, "Closest agent–obstacle pairs", _closest(pairs, k), len(pairs), "no pairs")


#: the paper's names of Figs. 4 and 5 (the figures now show exact body distances of the closest pairs)
plot_centre_distances = plot_agent_distances
plot_vertex_distances = plot_obstacle_distances


def _bound_lines(ax: Axes, bounds: list[float], colors: list[tuple[float, ...]]) -> None:
    uniq = sorted(set(bounds))
    if len(uniq) == 1:
        ax.axhline(uniq[0], color="0.4", lw=1.0, label="bound")
        ax.axhline(-uniq[0], color="0.4", lw=1.0)
        return
    for b, c in zip(bounds, colors, strict=True):
        ax.axhline(b, color=c, lw=0.7, alpha=0.7)
        ax.axhline(-b, color=c, lw=0.7, alpha=0.7)


def plot_inputs(log: RunLog) -> Figure:
    """Fig. 6: v and omega of every agent over time (held over each step, a colour and a line style per
    agent so that overlapping agents stay apart), with the bounds."""
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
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
        style = {"color": cols[i], "ls": agent_linestyle(i), "lw": 1.4, "label": _label(log, i), "baseline": None}
        ax_v.stairs(U[i, :, 0], edges, **style)
        ax_w.stairs(U[i, :, 1], edges, **style)
    _bound_lines(ax_v, [a.robot.v_max for a in log.scenario.agents], cols)
    _bound_lines(ax_w, [a.robot.omega_max for a in log.scenario.agents], cols)
    ax_v.set_ylabel("v [m/s]")
    ax_w.set_ylabel(r"$\omega$ [rad/s]")
    ax_w.set_xlabel("time [s]")
    for ax in (ax_v, ax_w):
        ax.grid(True, lw=0.3, alpha=0.5)
    if A <= 12:
        ax_v.legend(**_OUTSIDE)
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
FIGURES: dict[str, Callable[..., Figure]] = {
    "fig3_trajectories": plot_trajectories,
    "fig4_centre_distances": plot_agent_distances,
    "fig5_vertex_distances": plot_obstacle_distances,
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


def rest_instant(log: RunLog, tol: float = 0.02) -> int:
    """The first sampling instant from which no body vertex of any agent moves more than ``tol`` [m] per step
    (``T``: the run ends moving). The disturbance's jitter of parked robots stays below the default."""
    W = metrics.body_vertices(log)  # (A, T+1, K, 2)
    if W.shape[0] == 0 or W.shape[1] < 2:
        return 0
    step = np.hypot(*np.moveaxis(np.diff(W, axis=1), -1, 0)).max(axis=(0, 2))  # (T,), NaN: unknown -> moving
    moving = np.flatnonzero(~(step <= tol))
    return int(moving[-1]) + 1 if moving.size else 0


def _announced_shapes(log: RunLog, i: int) -> list[np.ndarray] | None:
    """Agent ``i``'s announced sets in the head-point frame: its body grown by the disc B(s(k)), k = 1..N, the
    sets its neighbours keep away from (docs/formulation.md §4.3; None: s not reported)."""
    s = _params_s(log, i)
    if s is None:
        return None
    body = log.scenario.agents[i].body
    return [disc_grown_outline(body.vertices, float(m)) for m in s[1:]]


def _params_s(log: RunLog, i: int) -> list[float] | None:
    agents = log.params.get("agents") if isinstance(log.params, dict) else None
    entry = agents.get(log.agent_ids[i]) if isinstance(agents, dict) else None
    s = entry.get("s") if isinstance(entry, dict) else None
    return [float(v) for v in s] if isinstance(s, list | tuple) and len(s) > 1 else None


def _place(shape: np.ndarray, state: np.ndarray) -> np.ndarray:
    c, s = np.cos(state[2]), np.sin(state[2])
    return shape @ np.array([[c, s], [-s, c]]) + state[:2]


def animation_timing(
    log: RunLog, *, fps: float | None = None, every: int = 1, max_frames: int = 300, tail: float | None = 1.0
) -> tuple[list[int], list[int]]:
    """The instants :func:`animate` draws and each frame's duration [ms] (see there for the arguments)."""
    T1 = log.states.shape[1]
    if T1 == 0:
        raise ValueError("the run has no states to animate")
    end = T1 - 1 if tail is None else min(T1 - 1, rest_instant(log))
    frames = list(range(0, end + 1, max(1, int(every))))
    if frames[-1] != end:
        frames.append(end)
    if len(frames) > max_frames:
        frames = sorted({frames[int(k)] for k in np.linspace(0, len(frames) - 1, max(1, int(max_frames)))})
    if fps is not None:
        durations = [1000.0 / float(fps)] * len(frames)
    else:
        durations = [1000.0 * log.dt * (b - a) for a, b in zip(frames, frames[1:], strict=False)]
        durations.append(1000.0 * (log.dt if tail is None else float(tail)))
    return frames, [max(20, int(round(d / 10.0)) * 10) for d in durations]  # GIF stores centiseconds


def _animation_scene(log: RunLog, dpi: int, trail: int | None) -> tuple[Figure, Callable[[int], None]]:
    """The animation's figure and the function that moves it to instant k."""
    X = np.asarray(log.states, float)
    A, T = X.shape[0], log.n_steps
    plans = np.asarray(log.plans, float)
    has_plans = plans.ndim == 4 and plans.shape[:2] == (A, T) and plans.shape[2] > 0
    ax_w, ax_h = _scene_axes_size(log, 5.2)
    fig = Figure(figsize=(ax_w + 0.9, ax_h + 0.8), dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    x0, x1, _, _ = _scene_limits(log)
    _draw_static_scene(ax, log, 72.0 * ax_w / (x1 - x0))
    _setup_scene(ax, log)
    ax.set_title(_title(log, "Run"), fontsize=9)
    trails, bodies, plan_lines, names, sets = [], [], [], [], []
    shapes = [_announced_shapes(log, i) if has_plans else None for i in range(A)]
    for i in range(A):
        col = agent_color(i)
        (tr,) = ax.plot([], [], color=col, lw=1.2, zorder=5, label=f"{_label(log, i)} path")
        (pl,) = ax.plot(
            [], [], color=col, lw=0.9, ls=(0, (3.0, 1.5)), marker=".", ms=3, alpha=0.9, zorder=6,
            label=f"{_label(log, i)} plan",
        )  # fmt: skip
        body = Polygon(np.zeros((3, 2)), closed=True, fc=col, ec="k", lw=0.5, alpha=0.85, zorder=7)
        ax.add_patch(body)
        ann = PolyCollection([], facecolors="none", edgecolors=[col], alpha=0.45, linewidths=0.5, zorder=3)
        ann.set_label(f"{_label(log, i)} announced set")
        ax.add_collection(ann)
        name = ax.text(0, 0, _label(log, i), color=col, fontsize=8, fontweight="bold", ha="left", va="bottom")
        name.set_zorder(8)
        trails.append(tr)
        plan_lines.append(pl)
        bodies.append(body)
        sets.append(ann)
        names.append(name)
    stamp = ax.text(
        0.02, 0.98, "", transform=ax.transAxes, ha="left", va="top", fontsize=9,
        bbox={"fc": "w", "ec": "0.7", "alpha": 0.8}, zorder=10,
    )  # fmt: skip

    def update(k: int) -> None:
        lo = 0 if trail is None else max(0, k - int(trail))
        for i in range(A):
            trails[i].set_data(X[i, lo : k + 1, 0], X[i, lo : k + 1, 1])
            V = _world_body(log, i, X[i, k])
            bodies[i].set_xy(V)
            names[i].set_position((float(V[:, 0].max()), float(V[:, 1].max())))
            plan = plans[i, k] if has_plans and k < T else np.empty((0, 3))
            plan_lines[i].set_data(plan[:, 0], plan[:, 1])
            S = shapes[i]
            ok = S is not None and len(plan) == len(S) + 1 and bool(np.all(np.isfinite(plan)))
            sets[i].set_verts([_place(S[n], plan[n + 1]) for n in range(len(S))] if ok and S else [])
        stamp.set_text(f"step {k}   t = {k * log.dt:.1f} s")

    return fig, update


def animation_frame(log: RunLog, k: int, *, dpi: int = 80, trail: int | None = None) -> Figure:
    """The figure :func:`animate` draws at instant ``k``: bodies with ids, trails, plans, announced sets."""
    fig, update = _animation_scene(log, dpi, trail)
    update(int(k))
    return fig


def animate(
    log: RunLog,
    path: str | os.PathLike[str],
    *,
    fps: float | None = None,
    every: int = 1,
    max_frames: int = 300,
    dpi: int = 80,
    trail: int | None = None,
    tail: float | None = 1.0,
) -> Path:
    """Write an animated GIF of the run: bodies with their ids, trails, each agent's current plan and its
    announced set (the body at every plan stage k grown face-wise by s(k)), obstacles with their ids.

    One frame per ``every`` sampling instants (thinned further to at most ``max_frames``); ``trail``
    limits the trail to that many past instants (None: the whole path). Real time by default: each frame
    lasts the time to the next one (``every`` dt); ``fps`` sets a fixed rate instead. ``tail`` [s]: the
    animation ends at :func:`rest_instant` (the end of the last step of motion) and holds that frame ``tail``
    seconds (None: every instant of the run, the last frame held dt). Written atomically.
    """
    from PIL import Image  # pillow is a dependency; imported here to keep module import light

    frames, ms = animation_timing(log, fps=fps, every=every, max_frames=max_frames, tail=tail)
    fig, update = _animation_scene(log, dpi, trail)
    canvas = FigureCanvasAgg(fig)
    images = []
    for k in frames:
        update(k)
        canvas.draw()
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))

    def write(tmp: Path) -> None:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=ms, loop=0)

    return write_with(path, write)
