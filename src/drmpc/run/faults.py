"""Every injected fault in one place: the simulator's solver failures and the distributed runtime's drills.

* the scenario's ``faults`` (:func:`failure_steps`, seeded by :func:`fault_rng`): solves forced to fail, the
  same in ``drmpc run`` and ``drmpc launch``;
* the runtime's :class:`Faults` (``drmpc agent --delay-steps/--crash-at/--inject-bad/--forge-as``, parsed with
  :func:`parse_steps`), the malformed messages it publishes (:func:`bad_messages`) and the forged plans of the
  forgery drill (:func:`forged_plans`).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace

import numpy as np

from ..design import AgentParams
from ..errors import ScenarioError
from ..exchange import AssumedPlan, encode_plan
from ..scenario import Scenario

#: tag of the injected-failure streams (kept apart from the disturbance streams)
_FAULT_STREAM = 0xFA17


def fault_rng(scenario: Scenario, agent_id: str) -> np.random.Generator:
    """The injected-failure stream of one agent (``faults.probability``): scenario seed and agent id only."""
    return np.random.default_rng([int(scenario.seed), zlib.crc32(agent_id.encode()), _FAULT_STREAM])


def failure_steps(scenario: Scenario, steps: int, extra: dict[str, set[int]] | None = None) -> dict[str, set[int]]:
    """Steps (< ``steps``) at which each agent's solve is forced to fail: the scenario's ``faults.fail``
    ranges, one Bernoulli(``faults.probability``) draw per step from :func:`fault_rng`, and ``extra``."""
    out: dict[str, set[int]] = {}
    for aid, lo, hi in scenario.faults.fail:
        out.setdefault(aid, set()).update(range(lo, min(hi, steps - 1) + 1))
    p = float(scenario.faults.probability)
    if p > 0.0:
        for a in scenario.agents:
            hits = np.flatnonzero(fault_rng(scenario, a.id).random(steps) < p)
            out.setdefault(a.id, set()).update(int(k) for k in hits)
    for aid, st in (extra or {}).items():
        out.setdefault(aid, set()).update(int(k) for k in st if k < steps)
    return {aid: st for aid, st in out.items() if st}


@dataclass
class Faults:
    """Fault injection for tests and drills (``drmpc agent --delay-steps/--crash-at/--inject-bad``).

    ``delay_steps``: the plans of these steps are published ``delay_s`` seconds late (default: twice the
    deadline), past the neighbours' deadline. ``crash_at``: the process kills itself (SIGKILL, no clean-up)
    right after publishing its plan of that step. ``inject_bad``: at that step the agent also publishes one
    malformed message of each kind under its own key. ``fail_steps``: its solver fails at these steps.
    ``forge``: ``(victim, step)`` pairs - at that step the agent also publishes, with its own session and
    credentials, :func:`forged_plans` under the victim's key (a team member that lies: with the access rules of
    ``drmpc launch`` its certificate may not publish there).
    """

    delay_steps: frozenset[int] = frozenset()
    delay_s: float | None = None
    crash_at: int | None = None
    inject_bad: int | None = None
    fail_steps: frozenset[int] = frozenset()
    forge: tuple[tuple[str, int], ...] = ()


def parse_steps(text: str) -> frozenset[int]:
    """``"3-5"``, ``"2,7"`` or ``"3-5,9"`` -> the set of steps."""
    out: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        a, _, b = part.partition("-")
        try:
            lo, hi = int(a), int(b) if b else int(a)
        except ValueError:
            raise ScenarioError("--delay-steps", f"expected steps like 3-5 or 2,7, found {text!r}") from None
        if lo < 0 or hi < lo:
            raise ScenarioError("--delay-steps", f"expected an increasing range of steps >= 0, found {part!r}")
        out.update(range(lo, hi + 1))
    return frozenset(out)


def bad_messages(plan: AssumedPlan, fingerprint: str, t: int) -> dict[str, bytes]:
    """Malformed variants of a good plan message, one per check a receiver makes (for fault injection/tests)."""
    good = encode_plan(plan, fingerprint)
    other = "0123456789abcdef" if fingerprint != "0123456789abcdef" else "fedcba9876543210"
    nan_states = plan.states.copy()
    nan_states[3, 0] = np.nan
    out = {
        "garbage": b"\x00not a drmpc message\xff" * 3,
        "truncated": good[: len(good) // 2],
        "magic": b"XXXX" + good[4:],
        "version": good[:4] + bytes([99]) + good[5:],
        "fingerprint": encode_plan(plan, other),
        "nonfinite": encode_plan(replace(plan, states=nan_states), fingerprint),
        "shape": encode_plan(replace(plan, states=plan.states[:-1], margins=plan.margins[:-1]), fingerprint),
        "step": encode_plan(replace(plan, step=10**6), fingerprint),
        "sender": encode_plan(replace(plan, agent_id=plan.agent_id + "x"), fingerprint),
        "body": encode_plan(replace(plan, body=plan.body.grow(0.05)), fingerprint),
        "commit": encode_plan(replace(plan, commit=(plan.agent_id,)), fingerprint),  # commits to itself
    }
    return out


def forged_plans(
    scenario: Scenario, p: AgentParams, states: np.ndarray, step: int, steps: int, n: int = 5
) -> list[bytes]:
    """The forgery drill's messages: agent ``p.id``'s part of the initial plan (``states``, its t = 0 plan)
    replayed as its plans of steps ``step`` .. ``step + n - 1`` (well-formed, right fingerprint, sender and
    margins: only a receiver that checks consistency with the sender's previous announcement, or access rules,
    can refuse them)."""
    X = np.asarray(states, float)
    fp = scenario.fingerprint()
    steps_forged = range(step, min(step + n, steps))
    return [encode_plan(AssumedPlan(p.id, t, X.copy(), p.s.copy(), p.body), fp) for t in steps_forged]
