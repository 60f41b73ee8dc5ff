"""A new goal from ROS, applied without giving up recursive feasibility (docs/formulation.md §4.6).

The goal enters an agent's problem twice: as the cost reference and as the centre of the terminal set
(strict mode). Jumping to a far goal would leave the shifted candidate outside the new terminal set, so the
next problem could be infeasible and the fallback would steer by ``kappa`` toward a goal nobody checked.
:class:`GoalSteer` therefore **slides** the agent's goal toward the requested one, at most as far per step
as it can prove safe:

1. a requested goal is refused at once (with a reason) when its terminal region fails condition 5: the
   workspace wall, an obstacle, or a neighbour's terminal region leaves less room than ``beta``
   (:meth:`GoalSteer.clearance`);
2. each step, before the solve, the candidate goals ``g + lam (g* - g)``, ``lam = 1, 1/2, ..., 1/64``, are
   tried in turn; one is taken only if its terminal region passes condition 5 and the shifted candidate built
   toward it (``kappa`` toward the new goal on its last stage) satisfies **every row of this step's problem**
   in exact geometry (:meth:`Agent.check_plan`: dynamics, inputs, workspace, compatibility with the announced
   plan, terminal set, avoidance): then this step's problem is feasible, and from here on the §8 argument
   holds with the moved goal (conditions 1-4 do not depend on where the goal is; 5 was just checked);
3. if none passes, the goal stays where it is this step (``goal_blocked``) and is tried again next step.

In the hold terminal mode the terminal centre is the plan's own hold point h, not the goal, so the candidate
does not depend on the goal and the first fraction passes: the goal (with routing on, the route to it) is
only the cost reference from that step on, and safety and recursive feasibility hold as in theory.md §8
whatever it is. Condition 5 is still asked of a requested goal (conservative there: the goal's region is where
the robot comes to rest).

The applied plan never leaves the compatibility bound of the plan the neighbours were told, so a goal
change never surprises them. Known gap: condition 5 against a neighbour's terminal region uses that
neighbour's scenario goal; two neighbours re-targeted at once are each checked against the other's old goal.
The goal slides along the straight segment: one that would pass through an obstacle's clearance stops
short of it (send intermediate goals).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..core import point_polygon_distance

#: the fractions of the remaining way tried per step, largest first
FRACTIONS = tuple(0.5**i for i in range(7))


class GoalSteer:
    """Moves ``agent``'s goal toward the requested one (see the module docstring). ``agent`` is a
    :class:`drmpc.agents.Agent` (duck-typed: ``p``, ``all``, ``neighbours``, ``candidate``, ``check_plan``,
    ``relevance``, ``assign``, ``unwrap``)."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.scenario = agent.scenario
        self.target: np.ndarray | None = None

    # ---------------------------------------------------------------------------------- condition 5
    def clearance(self, goal: np.ndarray) -> tuple[float, str]:
        """Condition 5 for the agent's terminal region moved to ``goal``: the smallest slack (>= 0: passes)
        over the workspace walls, the obstacles and the neighbours' terminal regions, and which one it is."""
        a, sc = self.agent, self.scenario
        p = a.p
        d_min = float(sc.controller.d_min)
        beta = float(p.beta)
        x0, x1, y0, y1 = sc.workspace
        wall = float(min(goal[0] - x0, x1 - goal[0], goal[1] - y0, y1 - goal[1]))
        limits = [(wall - float(p.tube.r_p[-1]) - beta, "the workspace boundary")]
        R_m = float(p.rho + p.m[-1])
        for o in sc.obstacles:
            limits.append((point_polygon_distance(goal, o.polytope) - R_m - d_min - beta, f"obstacle {o.id}"))
        for j in a.neighbours:
            q = a.all[j]
            need = p.rho + q.rho + max(float(p.m[-1] + q.s[-1]), float(q.m[-1] + p.s[-1]))
            gap = float(np.linalg.norm(np.asarray(goal, float) - q.goal))
            limits.append((gap - need - d_min - beta - float(q.beta), f"the terminal region of agent {q.id}"))
        slack, what = min(limits, key=lambda kv: kv[0])
        return float(slack), what

    def request(self, goal: np.ndarray) -> str | None:
        """Take ``goal`` as the new target; returns why it is refused (and keeps the old target) or None."""
        goal = np.asarray(goal, float)
        slack, what = self.clearance(goal)
        if slack < 0:
            return f"its terminal region is {-slack:.3g} m too close to {what} (condition 5)"
        self.target = goal.copy()
        return None

    def retarget_route(self, goal: np.ndarray, x: np.ndarray) -> None:
        """With routing on (``controller.route``; ``auto`` turns it on in the hold mode for a far goal) the cost
        tracks the route's carrot, and the route was planned to the old goal: plan it anew from the robot to
        ``goal`` (:class:`drmpc.agents.Router`; when none exists the reference is the goal itself and the router
        tries again each step). The constraints never use the reference, so this changes no guarantee."""
        router = getattr(self.agent, "router", None)
        if router is None:
            return
        router.leave_schedule("goal from ROS: the team schedule was planned to the old goal")
        router.goal = np.asarray(goal, float).copy()
        router.route = None
        router.plan(np.asarray(x, float)[:2], reason="goal from ROS")

    # ------------------------------------------------------------------------------------- each step
    def step(self, measured: np.ndarray, plans: dict[str, Any]) -> dict[str, Any] | None:
        """Before the solve: move the goal as far toward the target as is verified safe (see above).
        Returns ``{"kind": "goal_applied" | "goal_moved" | "goal_blocked", ...}`` or None (nothing to do)."""
        a = self.agent
        if self.target is None:
            return None
        g0 = np.asarray(a.p.goal, float)
        if np.allclose(g0, self.target, atol=1e-12, rtol=0.0):
            self.target = None
            return None
        x = a.unwrap(np.asarray(measured, float))
        table = a.assign(a.relevance(plans))
        old = a.p
        for lam in FRACTIONS:
            g = self.target.copy() if lam == 1.0 else g0 + lam * (self.target - g0)
            if self.clearance(g)[0] < 0:
                continue
            a.p = replace(old, goal=g)
            Xc, Uc = a.candidate(x)
            if a.check_plan(Xc, Uc, plans, table).ok:
                reached = lam == 1.0
                if reached:
                    self.target = None
                self.retarget_route(g, x)
                return {"kind": "goal_applied" if reached else "goal_moved", "goal": g, "fraction": lam}
            a.p = old
        return {"kind": "goal_blocked", "goal": g0}
