"""The safety promises of docs/formulation.md §8 checked on a :class:`RunLog`, with the step each first breaks.

Safety means: no collision, every distance at least d_min (by step index and, in a distributed run, on the
states aligned by wall-clock time), every head point inside the workspace, every input
inside its bound, and no solve that *needs* the fallback (recursive feasibility; an injected failure is not a
break). The distances are the exact polygon distances of :mod:`drmpc.report.metrics`, never the optimiser's
constraints, so the check is independent of what the controller solved.

:class:`FirstBreaks` records the earliest break of each metric; :mod:`drmpc.report.guarantees` uses it for the
ISS checks too, so both halves of :func:`drmpc.report.guarantees.check_run` report breaks the same way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import metrics
from .intersample import continuous_distances
from .timealigned import time_aligned

if TYPE_CHECKING:
    from ..log import RunLog

#: the safety outcomes, in the order simultaneous breaks are reported
SAFETY = ("collision", "d_min", "state", "input", "infeasible")


class FirstBreaks:
    """The earliest break of each metric: ``{metric: {"step": int, "detail": str}}``.

    Of several breaks at the same step the first one recorded is kept.
    """

    def __init__(self) -> None:
        self.breaks: dict[str, dict[str, Any]] = {}

    def __contains__(self, metric: str) -> bool:
        return metric in self.breaks

    def hit(self, metric: str, step: int, detail: str) -> None:
        """Record a break of ``metric`` at ``step`` unless an earlier one is already recorded."""
        if metric not in self.breaks or step < self.breaks[metric]["step"]:
            self.breaks[metric] = {"step": int(step), "detail": detail}

    def ordered(self, order: tuple[str, ...]) -> dict[str, dict[str, Any]]:
        """The recorded breaks of the metrics in ``order``, in that order."""
        return {m: self.breaks[m] for m in order if m in self.breaks}


def earliest_break(breaks: dict[str, dict[str, Any]], group: tuple[str, ...]) -> dict[str, Any] | None:
    """The break of a metric of ``group`` at the earliest ``"step"`` (ties: the metric first in ``group``), as
    ``{"metric": name, **its entry}``; None when no metric of ``group`` broke."""
    found = [m for m in group if m in breaks]
    if not found:
        return None
    metric = min(found, key=lambda m: (breaks[m]["step"], group.index(m)))
    return {"metric": metric, **breaks[metric]}


def _distance_breaks(log: RunLog, breaks: FirstBreaks, distance_tol: float) -> None:
    """Collisions (distance <= 0) and d_min violations, body-body and body-obstacle, at the sampling instants
    and over the continuous motion between them."""
    ids = list(log.scenario.agent_ids)
    dmin = metrics.d_min(log)
    D = metrics.pairwise_distances(log)
    O = metrics.obstacle_distances(log)  # noqa: E741
    obs_ids = [o.id for o in log.scenario.obstacles]
    for t in range(log.states.shape[1]):
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                d = float(D[t, i, j])
                if d <= 0.0:
                    breaks.hit("collision", t, f"{ids[i]} and {ids[j]} overlap by {-d:.3g} m")
                if d < dmin - distance_tol:
                    breaks.hit("d_min", t, f"{ids[i]}-{ids[j]} distance {d:.4g} m < d_min {dmin:g}")
            for m in range(O.shape[2]):
                d = float(O[t, i, m])
                if d <= 0.0:
                    breaks.hit("collision", t, f"{ids[i]} touches obstacle {obs_ids[m]} ({d:.3g} m)")
                if d < dmin - distance_tol:
                    breaks.hit("d_min", t, f"{ids[i]}-{obs_ids[m]} distance {d:.4g} m < d_min {dmin:g}")
        if "d_min" in breaks and "collision" in breaks:
            break
    # the continuous motion between samples (drmpc.report.intersample): a sub-sampled point of the motion
    # closer than d_min is a real violation, found at step t (the motion t -> t+1)
    cont = continuous_distances(log, D, O, d_min=dmin)
    for t in range(cont.pairs.shape[0]):
        between = f"between steps {t} and {t + 1}"
        if "d_min" in breaks and "collision" in breaks and max(b["step"] for b in breaks.breaks.values()) <= t:
            break
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                d = float(cont.pairs[t, i, j])
                if d <= 0.0:
                    breaks.hit("collision", t, f"{ids[i]} and {ids[j]} overlap by {-d:.3g} m {between}")
                if d < dmin - distance_tol:
                    breaks.hit("d_min", t, f"{ids[i]}-{ids[j]} distance {d:.4g} m < d_min {dmin:g} {between}")
            for m in range(cont.obstacles.shape[2]):
                d = float(cont.obstacles[t, i, m])
                if d <= 0.0:
                    breaks.hit("collision", t, f"{ids[i]} touches obstacle {obs_ids[m]} ({d:.3g} m) {between}")
                if d < dmin - distance_tol:
                    breaks.hit("d_min", t, f"{ids[i]}-{obs_ids[m]} distance {d:.4g} m < d_min {dmin:g} {between}")


def _aligned_breaks(log: RunLog, breaks: FirstBreaks, distance_tol: float) -> dict[str, Any]:
    """A distributed run: collisions and d_min violations on the states aligned by wall-clock time
    (:mod:`drmpc.report.timealigned`), found at the earlier of the two agents' steps."""
    aligned = time_aligned(log, distance_tol=distance_tol)
    first = aligned.get("first")
    if first:
        a, b = first["agents"]
        sa, sb = first["steps"]
        what = "overlap" if first["metric"] == "collision" else f"distance {first['distance']:.4g} m < d_min"
        breaks.hit(
            first["metric"],
            min(sa, sb),
            f"{a} (step {sa}) and {b} (step {sb}) at the same wall-clock time {first['time']:.3f} s: {what}",
        )
    return aligned


def _bound_breaks(log: RunLog, breaks: FirstBreaks, input_tol: float, state_tol: float) -> None:
    """Head points outside the workspace (> state_tol) and inputs beyond their bounds (> input_tol)."""
    ids = list(log.scenario.agent_ids)
    sv = metrics.state_violation(log)
    for i, t in zip(*np.nonzero(sv > state_tol), strict=True):
        breaks.hit("state", int(t), f"{ids[i]} {sv[i, t]:.3g} m outside the workspace")
    iv = metrics.input_violation(log)
    for i, t in zip(*np.nonzero(iv > input_tol), strict=True):
        breaks.hit("input", int(t), f"{ids[i]} input {iv[i, t]:.3g} beyond its bound")


def _fallback_breaks(log: RunLog, breaks: FirstBreaks) -> dict[str, int]:
    """Fallback steps not caused by an injected failure are infeasible solves; returns both counts."""
    ids = list(log.scenario.agent_ids)
    injected = {(e.get("agent"), e.get("step")) for e in log.events if e.get("detail") == "injected failure"}
    status = np.asarray(log.status).astype(str)
    n_injected = n_infeasible = 0
    for i, t in zip(*np.nonzero(status == "fallback"), strict=True):
        if (ids[i], int(t)) in injected:
            n_injected += 1
            continue
        n_infeasible += 1
        why = next((e.get("detail") for e in log.events if e.get("agent") == ids[i] and e.get("step") == int(t)), "")
        breaks.hit("infeasible", int(t), f"{ids[i]} solve failed ({why}); fallback applied")
    return {"injected": n_injected, "infeasible": n_infeasible}


def check_safety(
    log: RunLog,
    *,
    distance_tol: float = 1e-9,
    input_tol: float = 1e-6,
    state_tol: float = 1e-9,
) -> dict[str, Any]:
    """The safety promises on a run: ``{"first_break": {metric: {"step", "detail"}}, "first": the earliest
    break of :data:`SAFETY` or None, "counts": {"injected": n, "infeasible": n}}``.

    Distances use the exact polygon distances of :mod:`drmpc.report.metrics`; a distributed run's states are
    also compared at the same wall-clock time (``"time_aligned"``, :func:`drmpc.report.timealigned.time_aligned`).
    """
    rec = FirstBreaks()
    _distance_breaks(log, rec, distance_tol)
    aligned = _aligned_breaks(log, rec, distance_tol)
    _bound_breaks(log, rec, input_tol, state_tol)
    counts = _fallback_breaks(log, rec)
    found = rec.ordered(SAFETY)
    return {"first_break": found, "first": earliest_break(found, SAFETY), "counts": counts, "time_aligned": aligned}
